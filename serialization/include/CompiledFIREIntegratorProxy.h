#ifndef OPENMM_SC_COMPILED_FIRE_INTEGRATOR_PROXY_H_
#define OPENMM_SC_COMPILED_FIRE_INTEGRATOR_PROXY_H_

#include "internal/windowsExportSpherocylinder.h"
#include "openmm/serialization/SerializationProxy.h"

namespace OpenMMSC {

/**
 * Serializes a CompiledFIREIntegrator to and from OpenMM's XML format: its parameters, constraint
 * tolerance, integration force groups and step-control state (current step, mixing, counters, and the
 * pending drift's energy and step).
 */
class OPENMM_EXPORT_SC CompiledFIREIntegratorProxy : public OpenMM::SerializationProxy {
public:
    CompiledFIREIntegratorProxy();
    void serialize(const void* object, OpenMM::SerializationNode& node) const;
    void* deserialize(const OpenMM::SerializationNode& node) const;
};

} // namespace OpenMMSC

#endif
