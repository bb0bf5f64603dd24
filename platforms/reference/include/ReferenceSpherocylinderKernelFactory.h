#ifndef OPENMM_SC_REFERENCE_KERNEL_FACTORY_H_
#define OPENMM_SC_REFERENCE_KERNEL_FACTORY_H_

#include "openmm/KernelFactory.h"

namespace OpenMMSC {

/**
 * Creates the Reference kernel for SpherocylinderForce. It is registered on the
 * Reference platform; the CPU platform has its own library (platforms/cpu).
 */
class ReferenceSpherocylinderKernelFactory : public OpenMM::KernelFactory {
public:
    OpenMM::KernelImpl* createKernelImpl(std::string name, const OpenMM::Platform& platform, OpenMM::ContextImpl& context) const;
};

} // namespace OpenMMSC

#endif
