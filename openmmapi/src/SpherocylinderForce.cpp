#include "SpherocylinderForce.h"
#include "internal/SpherocylinderContactFinder.h"
#include "internal/SpherocylinderForceImpl.h"
#include "openmm/OpenMMException.h"
#include "openmm/internal/AssertionUtilities.h"
#include "openmm/internal/ContextImpl.h"
#include <cmath>
#include <sstream>

using namespace OpenMMSC;
using namespace OpenMM;
using namespace std;

namespace {
void throwBadParameter(const char* parameter, double value, const char* requirement) {
    stringstream msg;
    msg << "SpherocylinderForce: " << parameter << " = " << value << " is invalid; it must be " << requirement;
    throw OpenMMException(msg.str());
}
}

SpherocylinderForce::SpherocylinderForce() : springConstant(1.0), dampingCoefficient(0.0), parallelThreshold(0.01), periodicBoundaries(false) {
}

int SpherocylinderForce::addRod(int end1, int end2, double diameter) {
    SpherocylinderForceImpl::validateRod(rods.size(), end1, end2, diameter);
    rods.push_back(RodInfo(end1, end2, diameter));
    return rods.size()-1;
}

void SpherocylinderForce::getRodParameters(int index, int& end1, int& end2, double& diameter) const {
    ASSERT_VALID_INDEX(index, rods);
    end1 = rods[index].end1;
    end2 = rods[index].end2;
    diameter = rods[index].diameter;
}

void SpherocylinderForce::setRodParameters(int index, int end1, int end2, double diameter) {
    ASSERT_VALID_INDEX(index, rods);
    SpherocylinderForceImpl::validateRod(index, end1, end2, diameter);
    rods[index] = RodInfo(end1, end2, diameter);
}

void SpherocylinderForce::setSpringConstant(double k) {
    if (!(k > 0.0 && isfinite(k)))
        throwBadParameter("springConstant", k, "positive and finite");
    springConstant = k;
}

void SpherocylinderForce::setDampingCoefficient(double c) {
    if (!(c >= 0.0 && isfinite(c)))
        throwBadParameter("dampingCoefficient", c, "zero or positive and finite");
    dampingCoefficient = c;
}

void SpherocylinderForce::setParallelThreshold(double theta) {
    if (!(theta >= 0.0 && theta < 0.5*M_PI))
        throwBadParameter("parallelThreshold", theta, "in [0, pi/2) radians");
    parallelThreshold = theta;
}

void SpherocylinderForce::updateParametersInContext(Context& context) {
    dynamic_cast<SpherocylinderForceImpl&>(getImplInContext(context)).updateParametersInContext(getContextImpl(context));
}

void SpherocylinderForce::setKernelProperty(const string& name, const string& value) {
    SpherocylinderForceImpl::validateKernelProperty(name, value);
    if (value.empty())
        kernelProperties.erase(name);
    else
        kernelProperties[name] = value;
}

string SpherocylinderForce::getKernelProperty(const string& name) const {
    SpherocylinderForceImpl::validateKernelProperty(name, "");
    map<string, string>::const_iterator found = kernelProperties.find(name);
    return (found == kernelProperties.end() ? string() : found->second);
}

void SpherocylinderForce::getNeighborListStatistics(Context& context, int& numBuilds, int& numGrowths, int& numPairs) {
    dynamic_cast<SpherocylinderForceImpl&>(getImplInContext(context)).getNeighborListStatistics(numBuilds, numGrowths, numPairs);
}

vector<double> SpherocylinderForce::getVirial(Context& context) {
    return dynamic_cast<SpherocylinderForceImpl&>(getImplInContext(context)).getVirial();
}

vector<double> SpherocylinderForce::findContacts(const vector<Vec3>& positions, const vector<Vec3>& boxVectors) const {
    int numParticles = positions.size();
    SpherocylinderForceImpl::validate(*this, numParticles);
    if (periodicBoundaries && boxVectors.size() != 3)
        throw OpenMMException("SpherocylinderForce: findContacts needs three box vectors for a periodic force");
    SpherocylinderContactFinder finder(*this);
    vector<RodPairContact> contacts;
    finder.findContacts(positions, periodicBoundaries ? &boxVectors[0] : NULL, contacts);
    vector<double> rows;
    rows.reserve(contacts.size()*getContactColumns());
    for (const RodPairContact& c : contacts) {
        Vec3 f = c.forceOnI();
        double row[ContactColumns];
        row[ContactRodI] = c.rodI;
        row[ContactRodJ] = c.rodJ;
        row[ContactS] = c.s;
        row[ContactT] = c.t;
        row[ContactClosestS] = c.sClosest;
        row[ContactClosestT] = c.tClosest;
        row[ContactOverlap] = c.overlap;
        row[ContactEnergy] = c.energy;
        for (int k = 0; k < 3; k++) {
            row[ContactForce+k] = f[k];
            row[ContactSeparation+k] = c.separation[k];
        }
        row[ContactEndI] = c.endFlagI;
        row[ContactEndJ] = c.endFlagJ;
        rows.insert(rows.end(), row, row+getContactColumns());
    }
    return rows;
}

ForceImpl* SpherocylinderForce::createImpl() const {
    return new SpherocylinderForceImpl(*this);
}
