#include "SpherocylinderForceProxy.h"
#include "SpherocylinderForce.h"
#include "openmm/OpenMMException.h"
#include "openmm/serialization/SerializationNode.h"
#include <sstream>

using namespace OpenMMSC;
using namespace OpenMM;
using namespace std;

SpherocylinderForceProxy::SpherocylinderForceProxy() : SerializationProxy("SpherocylinderForce") {
}

void SpherocylinderForceProxy::serialize(const void* object, SerializationNode& node) const {
    node.setIntProperty("version", 1);
    const SpherocylinderForce& force = *reinterpret_cast<const SpherocylinderForce*>(object);
    node.setIntProperty("forceGroup", force.getForceGroup());
    node.setStringProperty("name", force.getName());
    node.setDoubleProperty("springConstant", force.getSpringConstant());
    node.setDoubleProperty("dampingCoefficient", force.getDampingCoefficient());
    node.setDoubleProperty("parallelThreshold", force.getParallelThreshold());
    node.setBoolProperty("usesPeriodic", force.usesPeriodicBoundaryConditions());
    SerializationNode& rods = node.createChildNode("Rods");
    for (int i = 0; i < force.getNumRods(); i++) {
        int end1, end2;
        double diameter;
        force.getRodParameters(i, end1, end2, diameter);
        rods.createChildNode("Rod").setIntProperty("end1", end1).setIntProperty("end2", end2).setDoubleProperty("d", diameter);
    }
}

void* SpherocylinderForceProxy::deserialize(const SerializationNode& node) const {
    int version = node.getIntProperty("version");
    if (version != 1) {
        stringstream msg;
        msg << "SpherocylinderForceProxy: unsupported version " << version;
        throw OpenMMException(msg.str());
    }
    SpherocylinderForce* force = new SpherocylinderForce();
    try {
        force->setForceGroup(node.getIntProperty("forceGroup", 0));
        force->setName(node.getStringProperty("name", force->getName()));
        force->setSpringConstant(node.getDoubleProperty("springConstant"));
        force->setDampingCoefficient(node.getDoubleProperty("dampingCoefficient"));
        force->setParallelThreshold(node.getDoubleProperty("parallelThreshold"));
        force->setUsesPeriodicBoundaryConditions(node.getBoolProperty("usesPeriodic"));
        for (const SerializationNode& rod : node.getChildNode("Rods").getChildren())
            force->addRod(rod.getIntProperty("end1"), rod.getIntProperty("end2"), rod.getDoubleProperty("d"));
    }
    catch (...) {
        delete force;
        throw;
    }
    return force;
}
