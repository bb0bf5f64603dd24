#ifndef OPENMM_SC_CPU_KERNELS_H_
#define OPENMM_SC_CPU_KERNELS_H_

#include "ReferenceSpherocylinderKernels.h"
#include "openmm/KernelFactory.h"
#include "openmm/internal/ThreadPool.h"

namespace OpenMMSC {

/**
 * The CPU platform's SpherocylinderForce kernel: the Reference kernel's double-precision
 * arithmetic, with the neighbour-list build and the pair evaluation split into chunks on
 * the CPU platform's thread pool (its Threads property). The chunks are joined in order
 * and the forces summed in contact order, so the results equal Reference's bit for bit on
 * any number of threads.
 */
class CpuCalcSpherocylinderForceKernel : public ReferenceCalcSpherocylinderForceKernel {
public:
    CpuCalcSpherocylinderForceKernel(std::string name, const OpenMM::Platform& platform, OpenMM::ThreadPool& threads) :
            ReferenceCalcSpherocylinderForceKernel(name, platform) {
        threadPool = &threads;
    }
};

/** Creates the CPU kernel; registered on OpenMM's CPU platform. */
class CpuSpherocylinderKernelFactory : public OpenMM::KernelFactory {
public:
    OpenMM::KernelImpl* createKernelImpl(std::string name, const OpenMM::Platform& platform, OpenMM::ContextImpl& context) const;
};

} // namespace OpenMMSC

#endif
