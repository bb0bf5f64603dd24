#include "ReferenceSpherocylinderKernelFactory.h"
#include "ReferenceSpherocylinderKernels.h"
#include "ReferenceCompiledFIREKernel.h"
#include "openmm/OpenMMException.h"
#include "openmm/internal/ContextImpl.h"
#include "openmm/reference/ReferencePlatform.h"

using namespace OpenMMSC;
using namespace OpenMM;

extern "C" OPENMM_EXPORT void registerPlatforms() {
}

/**
 * Only the Reference platform itself: the CPU platform (a ReferencePlatform too) has its own library,
 * platforms/cpu, whichever order the two are loaded in. A static function, so that
 * registerSpherocylinderReferenceKernelFactories() reaches it even where another plugin's
 * registerKernelFactories() comes first in the global symbol scope (a program linked with both libraries).
 */
static void registerReferenceFactories() {
    for (int i = 0; i < Platform::getNumPlatforms(); i++) {
        Platform& platform = Platform::getPlatform(i);
        if (dynamic_cast<ReferencePlatform*>(&platform) != NULL && platform.getName() == "Reference") {
            platform.registerKernelFactory(CalcSpherocylinderForceKernel::Name(), new ReferenceSpherocylinderKernelFactory());
            platform.registerKernelFactory(IntegrateCompiledFIREStepKernel::Name(), new ReferenceSpherocylinderKernelFactory());
        }
    }
}

extern "C" OPENMM_EXPORT void registerKernelFactories() {
    registerReferenceFactories();
}

extern "C" OPENMM_EXPORT void registerSpherocylinderReferenceKernelFactories() {
    registerReferenceFactories();
}

KernelImpl* ReferenceSpherocylinderKernelFactory::createKernelImpl(std::string name, const Platform& platform, ContextImpl& context) const {
    if (name == CalcSpherocylinderForceKernel::Name())
        return new ReferenceCalcSpherocylinderForceKernel(name, platform);
    if (name == IntegrateCompiledFIREStepKernel::Name())
        return new ReferenceIntegrateCompiledFIREStepKernel(name, platform);
    throw OpenMMException((std::string("Tried to create kernel with illegal kernel name '")+name+"'").c_str());
}
