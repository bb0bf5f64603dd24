#ifndef OPENMM_SC_CPU_COMPILED_FIRE_KERNEL_H_
#define OPENMM_SC_CPU_COMPILED_FIRE_KERNEL_H_

#include "ReferenceCompiledFIREKernel.h"
#include "openmm/internal/ThreadPool.h"
#include <cstdlib>

namespace OpenMMSC {

/**
 * CompiledFIREIntegrator on the CPU platform: the Reference kernel's arithmetic, with its shares
 * (disjoint particles, their isolated constraints and the sites placed from them) run one per
 * thread of the CPU platform's pool, whose size is the platform's Threads property. A step is two
 * parallel passes (up to the sums; from the mixing to the sites), the sums added in share order,
 * so a trajectory depends on the number of threads only through the rounding of those sums, and
 * repeats exactly for a given number. A system with other constraints keeps one share (CCMA).
 *
 * A share is worth a thread only with enough particles: every parallel pass waits for the pool's
 * threads to wake and finish. On the shared 2-core development machine that wait cost more than
 * the passes over 8,000 massive particles (N = 4000 rods: a step 2.12 ms with two shares, 1.60 ms
 * with one, in one process, benchmarks/README.md), so by default a share needs at least
 * DEFAULT_PARTICLES_PER_SHARE massive particles; the environment variable
 * OPENMM_SC_FIRE_PARTICLES_PER_SHARE, read when the Context is made, sets another number.
 */
class CpuIntegrateCompiledFIREStepKernel : public ReferenceIntegrateCompiledFIREStepKernel {
public:
    CpuIntegrateCompiledFIREStepKernel(std::string name, const OpenMM::Platform& platform, OpenMM::ThreadPool& threads) :
            ReferenceIntegrateCompiledFIREStepKernel(name, platform), threadPool(threads) {
        setSharing(threads.getNumThreads(), particlesPerShare());
    }
    /** The fewest massive particles a share has by default. */
    static const int DEFAULT_PARTICLES_PER_SHARE = 32768;
    /** OPENMM_SC_FIRE_PARTICLES_PER_SHARE if set (a positive integer), else DEFAULT_PARTICLES_PER_SHARE. */
    static int particlesPerShare();
protected:
    void forEachShare(const std::function<void (int)>& work);
private:
    OpenMM::ThreadPool& threadPool;
};

} // namespace OpenMMSC

#endif
