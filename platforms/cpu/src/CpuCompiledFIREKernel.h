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
 * threads to wake and finish. By default a share has at least DEFAULT_PARTICLES_PER_SHARE massive
 * particles (N = 4000 rods, 8,000 massive particles, is split on 2 threads: measured in separate
 * processes on the shared 2-core development machine, a step took 1.02-1.07 ms with two shares
 * against 1.09-1.60 ms with one; benchmarks/results/fire_cpu_shares.json). The environment variable
 * OPENMM_SC_FIRE_PARTICLES_PER_SHARE, read when the Context is made, sets another number.
 */
class CpuIntegrateCompiledFIREStepKernel : public ReferenceIntegrateCompiledFIREStepKernel {
public:
    CpuIntegrateCompiledFIREStepKernel(std::string name, const OpenMM::Platform& platform, OpenMM::ThreadPool& threads) :
            ReferenceIntegrateCompiledFIREStepKernel(name, platform), threadPool(threads) {
        setSharing(threads.getNumThreads(), particlesPerShare());
    }
    /** The fewest massive particles a share has by default. */
    static const int DEFAULT_PARTICLES_PER_SHARE = 2048;
    /** OPENMM_SC_FIRE_PARTICLES_PER_SHARE if set (a positive integer), else DEFAULT_PARTICLES_PER_SHARE. */
    static int particlesPerShare();
protected:
    void forEachShare(const std::function<void (int)>& work);
private:
    OpenMM::ThreadPool& threadPool;
};

} // namespace OpenMMSC

#endif
