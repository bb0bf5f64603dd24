#include "CpuCompiledFIREKernel.h"
#include "openmm/OpenMMException.h"
#include <atomic>
#include <cstdlib>
#include <string>

using namespace OpenMMSC;
using namespace OpenMM;

int CpuIntegrateCompiledFIREStepKernel::particlesPerShare() {
    const char* value = getenv("OPENMM_SC_FIRE_PARTICLES_PER_SHARE");
    if (value == NULL || *value == '\0')
        return DEFAULT_PARTICLES_PER_SHARE;
    char* end;
    long count = strtol(value, &end, 10);
    if (*end != '\0' || count < 1 || count > 1000000000)
        throw OpenMMException(std::string("CompiledFIREIntegrator: OPENMM_SC_FIRE_PARTICLES_PER_SHARE = '")+value+
                              "' is invalid; it must be a positive integer");
    return (int) count;
}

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
