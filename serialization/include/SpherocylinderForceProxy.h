#ifndef OPENMM_SC_SPHEROCYLINDER_FORCE_PROXY_H_
#define OPENMM_SC_SPHEROCYLINDER_FORCE_PROXY_H_

#include "internal/windowsExportSpherocylinder.h"
#include "openmm/serialization/SerializationProxy.h"

namespace OpenMMSC {

/** Serializes a SpherocylinderForce to and from OpenMM's XML format. */
class OPENMM_EXPORT_SC SpherocylinderForceProxy : public OpenMM::SerializationProxy {
public:
    SpherocylinderForceProxy();
    void serialize(const void* object, OpenMM::SerializationNode& node) const;
    void* deserialize(const OpenMM::SerializationNode& node) const;
};

} // namespace OpenMMSC

#endif
