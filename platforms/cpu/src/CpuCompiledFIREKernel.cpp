#include "CpuCompiledFIREKernel.h"
#include <atomic>

using namespace OpenMMSC;
using namespace OpenMM;

void CpuIntegrateCompiledFIREStepKernel::forEachShare(const std::function<void (int)>& work) {
    int numShares = getNumShares();
    if (numShares < 2) {
        ReferenceIntegrateCompiledFIREStepKernel::forEachShare(work);
        return;
    }
    // Shares are taken in turn, so a thread the machine holds back does not hold the others up.
    std::atomic<int> next(0);
    threadPool.execute([&](ThreadPool& pool, int thread) {
        for (int share = next++; share < numShares; share = next++)
            work(share);
    });
    threadPool.waitForThreads();
}
