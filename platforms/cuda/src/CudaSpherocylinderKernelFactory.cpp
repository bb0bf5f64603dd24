/*
 * Registers the common SpherocylinderForce and CompiledFIREIntegrator kernels on OpenMM's CUDA platform.
 */
#include "CommonCompiledFIREKernel.h"
#include "CommonSpherocylinderKernels.h"
#include "openmm/KernelFactory.h"
#include "openmm/OpenMMException.h"
#include "openmm/internal/ContextImpl.h"
#include "openmm/cuda/CudaContext.h"
#include "openmm/cuda/CudaPlatform.h"

using namespace OpenMMSC;
using namespace OpenMM;

namespace {

/** Creates CommonCalcSpherocylinderForceKernel on the CUDA context of a Context. */
class CudaSpherocylinderKernelFactory : public KernelFactory {
public:
    KernelImpl* createKernelImpl(std::string name, const Platform& platform, ContextImpl& context) const {
        CudaContext& cu = *static_cast<CudaPlatform::PlatformData*>(context.getPlatformData())->contexts[0];
        if (name == CalcSpherocylinderForceKernel::Name())
            return new CommonCalcSpherocylinderForceKernel(name, platform, cu);
        if (name == IntegrateCompiledFIREStepKernel::Name())
            return new CommonIntegrateCompiledFIREStepKernel(name, platform, cu);
        throw OpenMMException((std::string("Tried to create kernel with illegal kernel name '")+name+"'").c_str());
    }
};

} // namespace

extern "C" OPENMM_EXPORT void registerPlatforms() {
}

extern "C" OPENMM_EXPORT void registerKernelFactories() {
    for (int i = 0; i < Platform::getNumPlatforms(); i++) {
        Platform& platform = Platform::getPlatform(i);
        if (platform.getName() == "CUDA") {
            platform.registerKernelFactory(CalcSpherocylinderForceKernel::Name(), new CudaSpherocylinderKernelFactory());
            platform.registerKernelFactory(IntegrateCompiledFIREStepKernel::Name(), new CudaSpherocylinderKernelFactory());
        }
    }
}

extern "C" OPENMM_EXPORT void registerSpherocylinderCudaKernelFactories() {
    registerKernelFactories();
}
