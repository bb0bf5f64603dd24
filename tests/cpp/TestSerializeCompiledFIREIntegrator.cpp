/* Round trip of CompiledFIREIntegrator through OpenMM's XML serializer: parameters and step-control state. */
#include "CompiledFIREIntegrator.h"
#include "openmm/OpenMMException.h"
#include "openmm/internal/AssertionUtilities.h"
#include "openmm/serialization/XmlSerializer.h"
#include <iostream>
#include <sstream>

using namespace OpenMM;
using namespace OpenMMSC;
using namespace std;

extern "C" void registerSpherocylinderSerializationProxies();

int main() {
    try {
        registerSpherocylinderSerializationProxies();
        CompiledFIREIntegrator integrator(0.004, 0.08, 2e-5, 7, 1.2, 0.4, 0.2, 0.97, -1.0, CompiledFIREIntegrator::FIRE2);
        integrator.setConstraintTolerance(1e-10);
        integrator.setIntegrationForceGroups(5);
        CompiledFIREIntegrator::StepControl control = integrator.getStepControl();
        control.stepSize = 0.03;
        control.alpha = 0.05;
        control.numPositive = 12;
        control.numResets = 4;
        control.drifted = true;
        control.energyBefore = 1.25;
        control.driftStepSize = 0.025;
        integrator.setStepControl(control);
        stringstream buffer;
        XmlSerializer::serialize<Integrator>(&integrator, "Integrator", buffer);
        CompiledFIREIntegrator* copy = dynamic_cast<CompiledFIREIntegrator*>(XmlSerializer::deserialize<Integrator>(buffer));
        ASSERT(copy != NULL);
        ASSERT_EQUAL(integrator.getStartStepSize(), copy->getStartStepSize());
        ASSERT_EQUAL(integrator.getMaxStepSize(), copy->getMaxStepSize());
        ASSERT_EQUAL(integrator.getMinStepSize(), copy->getMinStepSize());
        ASSERT_EQUAL(integrator.getMinPositiveSteps(), copy->getMinPositiveSteps());
        ASSERT_EQUAL(integrator.getStepIncrease(), copy->getStepIncrease());
        ASSERT_EQUAL(integrator.getStepDecrease(), copy->getStepDecrease());
        ASSERT_EQUAL(integrator.getAlphaStart(), copy->getAlphaStart());
        ASSERT_EQUAL(integrator.getAlphaDecay(), copy->getAlphaDecay());
        ASSERT_EQUAL(integrator.getUphillTolerance(), copy->getUphillTolerance());
        ASSERT_EQUAL(integrator.getVariant(), copy->getVariant());
        ASSERT_EQUAL(integrator.getConstraintTolerance(), copy->getConstraintTolerance());
        ASSERT_EQUAL(integrator.getIntegrationForceGroups(), copy->getIntegrationForceGroups());
        CompiledFIREIntegrator::StepControl copied = copy->getStepControl();
        ASSERT_EQUAL(control.stepSize, copied.stepSize);
        ASSERT_EQUAL(copy->getStepSize(), 0.03);
        ASSERT_EQUAL(control.alpha, copied.alpha);
        ASSERT_EQUAL(control.numPositive, copied.numPositive);
        ASSERT_EQUAL(control.numResets, copied.numResets);
        ASSERT_EQUAL(control.uphill, copied.uphill);
        ASSERT_EQUAL(control.drifted, copied.drifted);
        ASSERT_EQUAL(control.energyBefore, copied.energyBefore);
        ASSERT_EQUAL(control.driftStepSize, copied.driftStepSize);
        delete copy;
    }
    catch (const exception& e) {
        cout << "exception: " << e.what() << endl;
        return 1;
    }
    cout << "Done" << endl;
    return 0;
}
