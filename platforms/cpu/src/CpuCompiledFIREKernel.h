#ifndef OPENMM_SC_CPU_COMPILED_FIRE_KERNEL_H_
#define OPENMM_SC_CPU_COMPILED_FIRE_KERNEL_H_

#include "ReferenceCompiledFIREKernel.h"
#include "openmm/internal/ThreadPool.h"

namespace OpenMMSC {

/**
 * CompiledFIREIntegrator on the CPU platform: the Reference kernel's arithmetic, with its shares
 * (disjoint particles, their isolated constraints and the sites placed from them) run one per
 * thread of the CPU platform's pool, whose size is the platform's Threads property. A step is two
 * parallel passes (up to the sums; from the mixing to the sites), the sums added in share order,
 * so a trajectory depends on the number of threads only through the rounding of those sums, and
 * repeats exactly for a given number. A system with other constraints keeps one share (CCMA).
 */
class CpuIntegrateCompiledFIREStepKernel : public ReferenceIntegrateCompiledFIREStepKernel {
public:
    CpuIntegrateCompiledFIREStepKernel(std::string name, const OpenMM::Platform& platform, OpenMM::ThreadPool& threads) :
            ReferenceIntegrateCompiledFIREStepKernel(name, platform), threadPool(threads) {
        setMaxShares(threads.getNumThreads());
    }
protected:
    void forEachShare(const std::function<void (int)>& work);
private:
    OpenMM::ThreadPool& threadPool;
};

} // namespace OpenMMSC

#endif
