/*
 * Registers the common SpherocylinderForce and CompiledFIREIntegrator kernels on OpenMM's OpenCL platform.
 */
#include "CommonCompiledFIREKernel.h"
#include "CommonSpherocylinderKernels.h"
#include "openmm/KernelFactory.h"
#include "openmm/OpenMMException.h"
#include "openmm/internal/ContextImpl.h"
#include "openmm/opencl/OpenCLContext.h"
#include "openmm/opencl/OpenCLPlatform.h"

using namespace OpenMMSC;
using namespace OpenMM;

namespace {

/** Creates CommonCalcSpherocylinderForceKernel on the OpenCL context of a Context. */
class OpenCLSpherocylinderKernelFactory : public KernelFactory {
public:
    KernelImpl* createKernelImpl(std::string name, const Platform& platform, ContextImpl& context) const {
        OpenCLContext& cl = *static_cast<OpenCLPlatform::PlatformData*>(context.getPlatformData())->contexts[0];
        if (name == CalcSpherocylinderForceKernel::Name())
            return new CommonCalcSpherocylinderForceKernel(name, platform, cl);
        if (name == IntegrateCompiledFIREStepKernel::Name())
            return new CommonIntegrateCompiledFIREStepKernel(name, platform, cl);
        throw OpenMMException((std::string("Tried to create kernel with illegal kernel name '")+name+"'").c_str());
    }
};

} // namespace

extern "C" OPENMM_EXPORT void registerPlatforms() {
}

extern "C" OPENMM_EXPORT void registerKernelFactories() {
    for (int i = 0; i < Platform::getNumPlatforms(); i++) {
        Platform& platform = Platform::getPlatform(i);
        if (platform.getName() == "OpenCL") {
            platform.registerKernelFactory(CalcSpherocylinderForceKernel::Name(), new OpenCLSpherocylinderKernelFactory());
            platform.registerKernelFactory(IntegrateCompiledFIREStepKernel::Name(), new OpenCLSpherocylinderKernelFactory());
        }
    }
}

extern "C" OPENMM_EXPORT void registerSpherocylinderOpenCLKernelFactories() {
    registerKernelFactories();
}
