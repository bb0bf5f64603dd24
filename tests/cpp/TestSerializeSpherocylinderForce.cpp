/* Round trip of SpherocylinderForce through OpenMM's XML serializer, every field compared. */
#include "SpherocylinderForce.h"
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
        SpherocylinderForce force;
        force.setForceGroup(3);
        force.setName("rods");
        force.setSpringConstant(2.5);
        force.setDampingCoefficient(0.25);
        force.setParallelThreshold(0.05);
        force.setUsesPeriodicBoundaryConditions(true);
        force.addRod(0, 1, 1.0);
        force.addRod(2, 3, 1.4);
        force.addRod(5, 4, 0.7);
        stringstream buffer;
        XmlSerializer::serialize<SpherocylinderForce>(&force, "Force", buffer);
        SpherocylinderForce* copy = XmlSerializer::deserialize<SpherocylinderForce>(buffer);
        ASSERT_EQUAL(force.getForceGroup(), copy->getForceGroup());
        ASSERT_EQUAL(force.getName(), copy->getName());
        ASSERT_EQUAL(force.getSpringConstant(), copy->getSpringConstant());
        ASSERT_EQUAL(force.getDampingCoefficient(), copy->getDampingCoefficient());
        ASSERT_EQUAL(force.getParallelThreshold(), copy->getParallelThreshold());
        ASSERT_EQUAL(force.usesPeriodicBoundaryConditions(), copy->usesPeriodicBoundaryConditions());
        ASSERT_EQUAL(force.getNumRods(), copy->getNumRods());
        for (int i = 0; i < force.getNumRods(); i++) {
            int a1, a2, b1, b2;
            double da, db;
            force.getRodParameters(i, a1, a2, da);
            copy->getRodParameters(i, b1, b2, db);
            ASSERT_EQUAL(a1, b1);
            ASSERT_EQUAL(a2, b2);
            ASSERT_EQUAL(da, db);
        }
        delete copy;
    }
    catch (const exception& e) {
        cout << "exception: " << e.what() << endl;
        return 1;
    }
    cout << "Done" << endl;
    return 0;
}
