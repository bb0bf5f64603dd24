#include "CompiledFIREIntegratorProxy.h"
#include "CompiledFIREIntegrator.h"
#include "openmm/OpenMMException.h"
#include "openmm/serialization/SerializationNode.h"
#include <sstream>

using namespace OpenMMSC;
using namespace OpenMM;
using namespace std;

CompiledFIREIntegratorProxy::CompiledFIREIntegratorProxy() : SerializationProxy("CompiledFIREIntegrator") {
}

void CompiledFIREIntegratorProxy::serialize(const void* object, SerializationNode& node) const {
    node.setIntProperty("version", 1);
    const CompiledFIREIntegrator& integrator = *reinterpret_cast<const CompiledFIREIntegrator*>(object);
    node.setDoubleProperty("dtStart", integrator.getStartStepSize());
    node.setDoubleProperty("dtMax", integrator.getMaxStepSize());
    node.setDoubleProperty("dtMin", integrator.getMinStepSize());
    node.setIntProperty("nMin", integrator.getMinPositiveSteps());
    node.setDoubleProperty("fInc", integrator.getStepIncrease());
    node.setDoubleProperty("fDec", integrator.getStepDecrease());
    node.setDoubleProperty("alphaStart", integrator.getAlphaStart());
    node.setDoubleProperty("fAlpha", integrator.getAlphaDecay());
    node.setDoubleProperty("uphillTolerance", integrator.getUphillTolerance());
    node.setIntProperty("variant", integrator.getVariant());
    node.setDoubleProperty("constraintTolerance", integrator.getConstraintTolerance());
    node.setIntProperty("integrationForceGroups", integrator.getIntegrationForceGroups());
    CompiledFIREIntegrator::StepControl control = integrator.getStepControl();
    SerializationNode& state = node.createChildNode("StepControl");
    state.setDoubleProperty("stepSize", control.stepSize).setDoubleProperty("alpha", control.alpha);
    state.setIntProperty("numPositive", control.numPositive).setIntProperty("numResets", control.numResets);
    state.setBoolProperty("uphill", control.uphill).setBoolProperty("drifted", control.drifted);
    state.setDoubleProperty("energyBefore", control.energyBefore).setDoubleProperty("driftStepSize", control.driftStepSize);
}

void* CompiledFIREIntegratorProxy::deserialize(const SerializationNode& node) const {
    int version = node.getIntProperty("version");
    if (version != 1) {
        stringstream msg;
        msg << "CompiledFIREIntegratorProxy: unsupported version " << version;
        throw OpenMMException(msg.str());
    }
    CompiledFIREIntegrator* integrator = new CompiledFIREIntegrator(node.getDoubleProperty("dtStart"), node.getDoubleProperty("dtMax"),
            node.getDoubleProperty("dtMin"), node.getIntProperty("nMin"), node.getDoubleProperty("fInc"), node.getDoubleProperty("fDec"),
            node.getDoubleProperty("alphaStart"), node.getDoubleProperty("fAlpha"), node.getDoubleProperty("uphillTolerance"),
            (CompiledFIREIntegrator::Variant) node.getIntProperty("variant"));
    try {
        integrator->setConstraintTolerance(node.getDoubleProperty("constraintTolerance"));
        integrator->setIntegrationForceGroups(node.getIntProperty("integrationForceGroups"));
        const SerializationNode& state = node.getChildNode("StepControl");
        CompiledFIREIntegrator::StepControl control;
        control.stepSize = state.getDoubleProperty("stepSize");
        control.alpha = state.getDoubleProperty("alpha");
        control.numPositive = state.getIntProperty("numPositive");
        control.numResets = state.getIntProperty("numResets");
        control.uphill = state.getBoolProperty("uphill");
        control.drifted = state.getBoolProperty("drifted");
        control.energyBefore = state.getDoubleProperty("energyBefore");
        control.driftStepSize = state.getDoubleProperty("driftStepSize");
        integrator->setStepControl(control);
    }
    catch (...) {
        delete integrator;
        throw;
    }
    return integrator;
}
