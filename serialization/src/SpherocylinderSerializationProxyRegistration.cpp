#include "CompiledFIREIntegrator.h"
#include "CompiledFIREIntegratorProxy.h"
#include "SpherocylinderForce.h"
#include "SpherocylinderForceProxy.h"
#include "openmm/serialization/SerializationProxy.h"
#include <typeinfo>

using namespace OpenMMSC;
using namespace OpenMM;

extern "C" OPENMM_EXPORT_SC void registerSpherocylinderSerializationProxies();

/** Registers the proxies when the library is loaded. */
extern "C" void __attribute__((constructor)) registerSpherocylinderSerializationProxiesOnLoad() {
    registerSpherocylinderSerializationProxies();
}

extern "C" OPENMM_EXPORT_SC void registerSpherocylinderSerializationProxies() {
    SerializationProxy::registerProxy(typeid(SpherocylinderForce), new SpherocylinderForceProxy());
    SerializationProxy::registerProxy(typeid(CompiledFIREIntegrator), new CompiledFIREIntegratorProxy());
}
