#include "CpuSpherocylinderKernels.h"
#include "CpuCompiledFIREKernel.h"
#include "openmm/OpenMMException.h"
#include "openmm/cpu/CpuPlatform.h"
#include "openmm/internal/ContextImpl.h"

using namespace OpenMMSC;
using namespace OpenMM;

extern "C" OPENMM_EXPORT void registerPlatforms() {
}

/** Registers on the CPU platform; static for the same reason as the Reference library's. */
static void registerCpuFactories() {
    for (int i = 0; i < Platform::getNumPlatforms(); i++) {
        Platform& platform = Platform::getPlatform(i);
        if (dynamic_cast<CpuPlatform*>(&platform) != NULL) {
            platform.registerKernelFactory(CalcSpherocylinderForceKernel::Name(), new CpuSpherocylinderKernelFactory());
            platform.registerKernelFactory(IntegrateCompiledFIREStepKernel::Name(), new CpuSpherocylinderKernelFactory());
        }
    }
}

extern "C" OPENMM_EXPORT void registerKernelFactories() {
    registerCpuFactories();
}

extern "C" OPENMM_EXPORT void registerSpherocylinderCpuKernelFactories() {
    registerCpuFactories();
}

KernelImpl* CpuSpherocylinderKernelFactory::createKernelImpl(std::string name, const Platform& platform, ContextImpl& context) const {
    if (name == CalcSpherocylinderForceKernel::Name())
        return new CpuCalcSpherocylinderForceKernel(name, platform, CpuPlatform::getPlatformData(context).threads);
    // The CPU platform's Context data extends the Reference platform's: the Reference FIRE kernel's shares run on its threads.
    if (name == IntegrateCompiledFIREStepKernel::Name())
        return new CpuIntegrateCompiledFIREStepKernel(name, platform, CpuPlatform::getPlatformData(context).threads);
    throw OpenMMException((std::string("Tried to create kernel with illegal kernel name '")+name+"'").c_str());
}
