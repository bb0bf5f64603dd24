#include "SpherocylinderForce.h"
#include "SpherocylinderForceProxy.h"
#include "openmm/serialization/SerializationProxy.h"
#include <typeinfo>

using namespace OpenMMSC;
using namespace OpenMM;

extern "C" OPENMM_EXPORT_SC void registerSpherocylinderSerializationProxies();

/** Registers the proxy when the library is loaded. */
extern "C" void __attribute__((constructor)) registerSpherocylinderSerializationProxiesOnLoad() {
    registerSpherocylinderSerializationProxies();
}

extern "C" OPENMM_EXPORT_SC void registerSpherocylinderSerializationProxies() {
    SerializationProxy::registerProxy(typeid(SpherocylinderForce), new SpherocylinderForceProxy());
}
