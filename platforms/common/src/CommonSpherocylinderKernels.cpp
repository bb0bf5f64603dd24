#include "CommonSpherocylinderKernels.h"
#include "CommonSpherocylinderKernelSources.h"
#include "internal/SpherocylinderForceImpl.h"
#include "openmm/OpenMMException.h"
#include "openmm/VirtualSite.h"
#include "openmm/common/ComputeForceInfo.h"
#include "openmm/common/ContextSelector.h"
#include "openmm/internal/ContextImpl.h"
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <sstream>

using namespace OpenMMSC;
using namespace OpenMM;
using namespace std;

namespace {

/** Slots of the flags array (the same numbers as in spherocylinder.cc). */
const int FLAG_REBUILD = 0, FLAG_PAIR_COUNT = 1, FLAG_LENGTH_EXCEEDED = 2, FLAG_REBUILT = 3, FLAG_NOT_FINITE = 4, FLAG_BAD_ROD = 5;
const int NUM_FLAGS = 8;

Vec3 minimumImage(Vec3 d, const Vec3* box) {
    d -= box[2]*floor(d[2]/box[2][2]+0.5);
    d -= box[1]*floor(d[1]/box[1][1]+0.5);
    d -= box[0]*floor(d[0]/box[0][0]+0.5);
    return d;
}

double faceWidth(const Vec3* box, int k) {
    double volume = box[0][0]*box[1][1]*box[2][2];
    Vec3 n = box[(k+1)%3].cross(box[(k+2)%3]);
    return volume/sqrt(n.dot(n));
}

bool listsOption(const char* variable, const string& option) {
    const char* value = getenv(variable);
    if (value == NULL)
        return false;
    string text = string(",")+value+",";
    return (text.find(","+option+",") != string::npos || text.find(",all,") != string::npos);
}

} // namespace

/** Rods are the particle groups: OpenMM keeps a rod's ends together when it reorders atoms. */
class CommonCalcSpherocylinderForceKernel::ForceInfo : public ComputeForceInfo {
public:
    ForceInfo(const SpherocylinderForce& force) : force(force) {
    }
    int getNumParticleGroups() {
        return force.getNumRods();
    }
    void getParticlesInGroup(int index, vector<int>& particles) {
        int p1, p2;
        double diameter;
        force.getRodParameters(index, p1, p2, diameter);
        particles = {p1, p2};
    }
    bool areGroupsIdentical(int group1, int group2) {
        int p1, p2;
        double d1, d2;
        force.getRodParameters(group1, p1, p2, d1);
        force.getRodParameters(group2, p1, p2, d2);
        return (d1 == d2);
    }
private:
    const SpherocylinderForce& force;
};

class CommonCalcSpherocylinderForceKernel::ReorderListener : public ComputeContext::ReorderListener {
public:
    ReorderListener(CommonCalcSpherocylinderForceKernel& owner) : owner(owner) {
    }
    void execute() {
        owner.uploadIndices();
    }
private:
    CommonCalcSpherocylinderForceKernel& owner;
};

CommonCalcSpherocylinderForceKernel::CommonCalcSpherocylinderForceKernel(string name, const Platform& platform, ComputeContext& cc) :
        CalcSpherocylinderForceKernel(name, platform), cc(cc), info(NULL), hasPlanned(false), needsCompile(true),
        numRods(0), samplesPerRod(1), tableSize(0), maxPairs(0), numBuilds(0), numGrowths(0), numPairs(0) {
}

CommonCalcSpherocylinderForceKernel::~CommonCalcSpherocylinderForceKernel() {
}

string CommonCalcSpherocylinderForceKernel::literal(double value) const {
    stringstream s;
    s << setprecision(17) << scientific << value;
    if (!cc.getUseDoublePrecision() && !cc.getUseMixedPrecision())
        s << "f";
    return s.str();
}

void CommonCalcSpherocylinderForceKernel::initialize(const System& system, const SpherocylinderForce& force) {
    ContextSelector selector(cc);
    numRods = force.getNumRods();
    end1.resize(numRods);
    end2.resize(numRods);
    diameters.resize(numRods);
    for (int i = 0; i < numRods; i++)
        force.getRodParameters(i, end1[i], end2[i], diameters[i]);
    periodic = force.usesPeriodicBoundaryConditions();
    triclinic = periodic && cc.getBoxIsTriclinic();
    genericTriclinic = listsOption("OPENMM_SC_GENERIC", "triclinic");
    genericDamping = listsOption("OPENMM_SC_GENERIC", "damping");
    genericDiameter = listsOption("OPENMM_SC_GENERIC", "diameter");
    genericEnergy = listsOption("OPENMM_SC_GENERIC", "energy");
    const char* mixedGeometry = getenv("OPENMM_SC_MIXED_GEOMETRY");
    singleGeometry = (cc.getUseMixedPrecision() && mixedGeometry != NULL && string(mixedGeometry) == "single");
    const char* skinText = getenv("OPENMM_SC_SKIN");
    skinFraction = (skinText != NULL ? atof(skinText) : 0.25);
    if (!(skinFraction > 0.0))
        throw OpenMMException("SpherocylinderForce: OPENMM_SC_SKIN must be a positive number");

    // Where each cap centre's velocity comes from (damping): itself, or the two particles of a TwoParticleAverageSite.
    velocityParticles.assign(4*numRods, 0);
    velocityWeights.assign(4*numRods, 0.0);
    for (int i = 0; i < numRods; i++)
        for (int end = 0; end < 2; end++) {
            int p = (end == 0 ? end1[i] : end2[i]);
            int a = p, b = p;
            double wa = 1.0, wb = 0.0;
            if (system.isVirtualSite(p)) {
                const TwoParticleAverageSite* site = dynamic_cast<const TwoParticleAverageSite*>(&system.getVirtualSite(p));
                if (site == NULL) {
                    if (force.getDampingCoefficient() != 0.0) {
                        stringstream msg;
                        msg << "SpherocylinderForce: damping needs the velocity of cap centre " << p
                            << ", which is a virtual site of a type other than TwoParticleAverageSite";
                        throw OpenMMException(msg.str());
                    }
                }
                else {
                    a = site->getParticle(0);
                    b = site->getParticle(1);
                    wa = site->getWeight(0);
                    wb = site->getWeight(1);
                }
            }
            velocityParticles[4*i+2*end] = a;
            velocityParticles[4*i+2*end+1] = b;
            velocityWeights[4*i+2*end] = wa;
            velocityWeights[4*i+2*end+1] = wb;
        }
    bool doubleGeometry = (cc.getUseDoublePrecision() || (cc.getUseMixedPrecision() && !singleGeometry));
    bool mixedIsDouble = (cc.getUseDoublePrecision() || cc.getUseMixedPrecision());
    int n = max(numRods, 1);
    rodEnds.initialize<mm_int2>(cc, n, "rodEnds");
    velocityAtomArray.initialize<mm_int4>(cc, n, "rodVelocityAtoms");
    if (mixedIsDouble) {
        rodCentre.initialize<mm_double4>(cc, n, "rodCentre");
        buildPositions.initialize<mm_double4>(cc, 2*n, "rodBuildPositions");
    }
    else {
        rodCentre.initialize<mm_float4>(cc, n, "rodCentre");
        buildPositions.initialize<mm_float4>(cc, 2*n, "rodBuildPositions");
    }
    if (doubleGeometry) {
        rodAxis.initialize<mm_double4>(cc, n, "rodAxis");
        rodDiameter.initialize<double>(cc, n, "rodDiameter");
        velocityWeightArray.initialize<mm_double4>(cc, n, "rodVelocityWeights");
    }
    else {
        rodAxis.initialize<mm_float4>(cc, n, "rodAxis");
        rodDiameter.initialize<float>(cc, n, "rodDiameter");
        velocityWeightArray.initialize<mm_float4>(cc, n, "rodVelocityWeights");
    }
    flags.initialize<int>(cc, NUM_FLAGS, "rodFlags");
    hostFlags.assign(NUM_FLAGS, 0);
    flags.upload(hostFlags);
    uploadIndices();
    setParameters(force);
    info = new ForceInfo(force);
    cc.addForce(info);
    cc.addReorderListener(new ReorderListener(*this));
}

void CommonCalcSpherocylinderForceKernel::uploadIndices() {
    if (numRods == 0)
        return;
    const vector<int>& order = cc.getAtomIndex();
    vector<int> current(order.size());
    for (int i = 0; i < (int) order.size(); i++)
        current[order[i]] = i;
    vector<mm_int2> ends(numRods);
    vector<mm_int4> atoms(numRods);
    for (int i = 0; i < numRods; i++) {
        ends[i] = mm_int2(current[end1[i]], current[end2[i]]);
        const int* v = &velocityParticles[4*i];
        atoms[i] = mm_int4(current[v[0]], current[v[1]], current[v[2]], current[v[3]]);
    }
    rodEnds.upload(ends);
    velocityAtomArray.upload(atoms);
    // Reordering may have moved rods by whole box vectors: rebuild the list.
    hostFlags.assign(NUM_FLAGS, 0);
    hostFlags[FLAG_REBUILD] = 1;
    flags.upload(hostFlags);
}

void CommonCalcSpherocylinderForceKernel::copyParametersToContext(ContextImpl& context, const SpherocylinderForce& force) {
    ContextSelector selector(cc);
    setParameters(force);
}

void CommonCalcSpherocylinderForceKernel::setParameters(const SpherocylinderForce& force) {
    // SpherocylinderForceImpl has checked that the rods' end particles are unchanged.
    for (int i = 0; i < numRods; i++) {
        int p1, p2;
        force.getRodParameters(i, p1, p2, diameters[i]);
    }
    springConstant = force.getSpringConstant();
    dampingCoefficient = force.getDampingCoefficient();
    double s = sin(force.getParallelThreshold());
    sin2Threshold = s*s;
    useBand = (sin2Threshold > 0.0);
    damping = (dampingCoefficient != 0.0 || genericDamping);
    singleDiameter = !genericDiameter;
    for (int i = 1; i < numRods; i++)
        if (diameters[i] != diameters[0])
            singleDiameter = false;
    if (numRods > 0) {
        bool doubleGeometry = (rodAxis.getElementSize() == sizeof(mm_double4));
        if (doubleGeometry) {
            rodDiameter.upload(diameters);
            vector<mm_double4> w(numRods);
            for (int i = 0; i < numRods; i++)
                w[i] = mm_double4(velocityWeights[4*i], velocityWeights[4*i+1], velocityWeights[4*i+2], velocityWeights[4*i+3]);
            velocityWeightArray.upload(w);
        }
        else {
            vector<float> d(diameters.begin(), diameters.end());
            rodDiameter.upload(d);
            vector<mm_float4> w(numRods);
            for (int i = 0; i < numRods; i++)
                w[i] = mm_float4(velocityWeights[4*i], velocityWeights[4*i+1], velocityWeights[4*i+2], velocityWeights[4*i+3]);
            velocityWeightArray.upload(w);
        }
    }
    // Diameters set the cell grid and the skin: plan again at the next evaluation.
    hasPlanned = false;
    needsCompile = true;
    if (info != NULL)
        cc.invalidateMolecules(info);
}

void CommonCalcSpherocylinderForceKernel::plan(ContextImpl& context) {
    vector<Vec3> positions;
    context.getPositions(positions);
    Vec3 box[3];
    cc.getPeriodicBoxVectors(box[0], box[1], box[2]);
    maxLength = 0.0;
    maxDiameter = 0.0;
    for (int i = 0; i < numRods; i++) {
        for (int p : {end1[i], end2[i]})
            if (!(isfinite(positions[p][0]) && isfinite(positions[p][1]) && isfinite(positions[p][2]))) {
                stringstream msg;
                msg << "SpherocylinderForce: position of particle " << p << " (a cap centre of rod " << i << ") is not finite: ("
                    << positions[p][0] << ", " << positions[p][1] << ", " << positions[p][2] << ")";
                throw OpenMMException(msg.str());
            }
        Vec3 axis = positions[end2[i]]-positions[end1[i]];
        if (periodic)
            axis = minimumImage(axis, box);
        maxLength = max(maxLength, sqrt(axis.dot(axis)));
        maxDiameter = max(maxDiameter, diameters[i]);
    }
    // Room for rods that stretch a little (constraint tolerance) before the plan is redone.
    halfLengthLimit = 0.5*maxLength*(1+1e-3)+1e-9;
    skin = skinFraction*maxDiameter;
    double reach = maxDiameter+skin;
    int samples = (halfLengthLimit > 0 ? (int) ceil(2*halfLengthLimit/(2*reach))+1 : 1);
    double spacing = (samples > 1 ? 2*halfLengthLimit/(samples-1) : 0.0);
    double radius = reach+spacing;
    prefilter2 = pow(radius*(1+5e-4)+1e-9, 2);
    cellWidth = radius*(1+1e-3)+2e-9;
    int newTable = 1024;
    while (newTable < 2*numRods*samples)
        newTable *= 2;
    if (samples != samplesPerRod || newTable != tableSize || !sampleNext.isInitialized()) {
        samplesPerRod = samples;
        tableSize = newTable;
        if (cellHead.isInitialized()) {
            cellHead.resize(tableSize);
            sampleNext.resize(numRods*samplesPerRod);
            sampleCell.resize(numRods*samplesPerRod);
        }
        else {
            cellHead.initialize<int>(cc, tableSize, "rodCellHead");
            sampleNext.initialize<int>(cc, max(1, numRods*samplesPerRod), "rodSampleNext");
            sampleCell.initialize<mm_int4>(cc, max(1, numRods*samplesPerRod), "rodSampleCell");
        }
        needsCompile = true;
    }
    if (!pairs.isInitialized()) {
        maxPairs = max(1024, 8*numRods);
        pairs.initialize<mm_int2>(cc, maxPairs, "rodPairs");
    }
    hasPlanned = true;
}

void CommonCalcSpherocylinderForceKernel::compile() {
    map<string, string> defines;
    defines["NUM_RODS"] = cc.intToString(numRods);
    defines["SAMPLES_PER_ROD"] = cc.intToString(samplesPerRod);
    defines["TABLE_MASK"] = cc.intToString(tableSize-1);
    defines["PADDED_NUM_ATOMS"] = cc.intToString(cc.getPaddedNumAtoms());
    defines["SPRING_CONSTANT"] = literal(springConstant);
    defines["PARALLEL_SIN2"] = literal(1e-14);
    defines["SPHERE_LENGTH2"] = literal(1e-24);
    defines["SKIN"] = literal(skin);
    defines["HALF_SKIN2"] = literal(0.25*skin*skin);
    defines["MAX_HALF_LENGTH"] = literal(halfLengthLimit);
    if (periodic) {
        defines["USE_PERIODIC"] = "1";
        if (triclinic || genericTriclinic)
            defines["TRICLINIC"] = "1";
    }
    if (useBand) {
        defines["USE_BAND"] = "1";
        defines["SIN2_THRESHOLD"] = literal(sin2Threshold);
    }
    if (damping) {
        defines["USE_DAMPING"] = "1";
        defines["DAMPING"] = literal(dampingCoefficient);
    }
    if (singleDiameter) {
        defines["SINGLE_DIAMETER"] = "1";
        defines["DIAMETER"] = literal(numRods > 0 ? diameters[0] : 1.0);
    }
    if (singleGeometry)
        defines["USE_SINGLE_GEOMETRY"] = "1";
    ComputeProgram program = cc.compileProgram(CommonSpherocylinderKernelSources::spherocylinder, defines);
    prepareKernel = program->createKernel("prepareRods");
    clearKernel = program->createKernel("clearCells");
    assignKernel = program->createKernel("assignSamples");
    findKernel = program->createKernel("findPairs");
    finishKernel = program->createKernel("finishBuild");
    forceKernel = program->createKernel("computeForces");
    forceEnergyKernel = program->createKernel("computeForcesAndEnergy");
    ArrayInterface& correction = (cc.getUseMixedPrecision() ? cc.getPosqCorrection() : cc.getPosq());

    prepareKernel->addArg(cc.getPosq());
    prepareKernel->addArg(correction);
    prepareKernel->addArg(rodEnds);
    prepareKernel->addArg(rodCentre);
    prepareKernel->addArg(rodAxis);
    prepareKernel->addArg(buildPositions);
    prepareKernel->addArg(flags);
    prepareKernel->addArg(0);
    for (int i = 0; i < 5; i++)
        prepareKernel->addArg();

    clearKernel->addArg(cellHead);
    clearKernel->addArg(flags);

    assignKernel->addArg(rodCentre);
    assignKernel->addArg(rodAxis);
    assignKernel->addArg(cc.getPosq());
    assignKernel->addArg(correction);
    assignKernel->addArg(rodEnds);
    assignKernel->addArg(buildPositions);
    assignKernel->addArg(cellHead);
    assignKernel->addArg(sampleNext);
    assignKernel->addArg(sampleCell);
    assignKernel->addArg(flags);
    assignKernel->addArg(mm_int4(1, 1, 1, 0));
    assignKernel->addArg(); // cell width
    for (int i = 0; i < 5; i++)
        assignKernel->addArg();

    findKernel->addArg(rodCentre);
    findKernel->addArg(rodAxis);
    if (!singleDiameter)
        findKernel->addArg(rodDiameter);
    findKernel->addArg(cellHead);
    findKernel->addArg(sampleNext);
    findKernel->addArg(sampleCell);
    findKernel->addArg(pairs);
    findKernel->addArg(maxPairs);
    findKernel->addArg(flags);
    findKernel->addArg(mm_int4(1, 1, 1, 0));
    findKernel->addArg(); // cell width
    findKernel->addArg(); // prefilter
    for (int i = 0; i < 5; i++)
        findKernel->addArg();

    finishKernel->addArg(flags);

    for (ComputeKernel* kernel : {&forceKernel, &forceEnergyKernel}) {
        (*kernel)->addArg(pairs);
        (*kernel)->addArg(flags);
        (*kernel)->addArg(maxPairs);
        (*kernel)->addArg(rodCentre);
        (*kernel)->addArg(rodAxis);
        if (!singleDiameter)
            (*kernel)->addArg(rodDiameter);
        if (damping) {
            (*kernel)->addArg(cc.getVelm());
            (*kernel)->addArg(velocityAtomArray);
            (*kernel)->addArg(velocityWeightArray);
        }
        (*kernel)->addArg(rodEnds);
        (*kernel)->addArg(cc.getLongForceBuffer());
        (*kernel)->addArg(cc.getEnergyBuffer());
        for (int i = 0; i < 5; i++)
            (*kernel)->addArg();
    }
    needsCompile = false;
    for (int k = 0; k < 3; k++)
        lastBox[k] = Vec3();
}

void CommonCalcSpherocylinderForceKernel::setBoxArgs(ComputeKernel& kernel, int index) {
    Vec3 a, b, c;
    cc.getPeriodicBoxVectors(a, b, c);
    if (cc.getUseDoublePrecision() || cc.getUseMixedPrecision()) {
        kernel->setArg(index++, mm_double4(a[0], b[1], c[2], 0.0));
        kernel->setArg(index++, mm_double4(1.0/a[0], 1.0/b[1], 1.0/c[2], 0.0));
        kernel->setArg(index++, mm_double4(a[0], a[1], a[2], 0.0));
        kernel->setArg(index++, mm_double4(b[0], b[1], b[2], 0.0));
        kernel->setArg(index, mm_double4(c[0], c[1], c[2], 0.0));
    }
    else {
        kernel->setArg(index++, mm_float4((float) a[0], (float) b[1], (float) c[2], 0.0f));
        kernel->setArg(index++, mm_float4(1.0f/(float) a[0], 1.0f/(float) b[1], 1.0f/(float) c[2], 0.0f));
        kernel->setArg(index++, mm_float4((float) a[0], (float) a[1], (float) a[2], 0.0f));
        kernel->setArg(index++, mm_float4((float) b[0], (float) b[1], (float) b[2], 0.0f));
        kernel->setArg(index, mm_float4((float) c[0], (float) c[1], (float) c[2], 0.0f));
    }
}

void CommonCalcSpherocylinderForceKernel::updateCells() {
    Vec3 box[3];
    cc.getPeriodicBoxVectors(box[0], box[1], box[2]);
    for (int k = 0; k < 3; k++)
        numCells[k] = (periodic ? max(1, min(1 << 20, (int) floor(faceWidth(box, k)/cellWidth))) : 1);
    mm_int4 cells(numCells[0], numCells[1], numCells[2], 0);
    assignKernel->setArg(10, cells);
    findKernel->setArg(singleDiameter ? 8 : 9, cells);
    bool doubleArgs = (cc.getUseDoublePrecision() || cc.getUseMixedPrecision());
    int width = (singleDiameter ? 9 : 10);
    if (doubleArgs) {
        assignKernel->setArg(11, cellWidth);
        findKernel->setArg(width, cellWidth);
        findKernel->setArg(width+1, prefilter2);
    }
    else {
        assignKernel->setArg(11, (float) cellWidth);
        findKernel->setArg(width, (float) cellWidth);
        findKernel->setArg(width+1, (float) prefilter2);
    }
    setBoxArgs(prepareKernel, 8);
    setBoxArgs(assignKernel, 12);
    setBoxArgs(findKernel, width+2);
    int forceBox = 8+(singleDiameter ? 0 : 1)+(damping ? 3 : 0);
    setBoxArgs(forceKernel, forceBox);
    setBoxArgs(forceEnergyKernel, forceBox);
    for (int k = 0; k < 3; k++)
        lastBox[k] = box[k];
}

double CommonCalcSpherocylinderForceKernel::execute(ContextImpl& context, bool includeForces, bool includeEnergy) {
    if (numRods == 0)
        return 0.0;
    ContextSelector selector(cc);
    if (periodic && !triclinic && cc.getBoxIsTriclinic()) {
        triclinic = true;
        needsCompile = true;
    }
    bool forceRebuild = false;
    if (!hasPlanned) {
        plan(context);
        forceRebuild = true;
    }
    if (needsCompile) {
        compile();
        forceRebuild = true;
    }
    Vec3 box[3];
    cc.getPeriodicBoxVectors(box[0], box[1], box[2]);
    if (periodic) {
        if (!triclinic && (box[1][0] != 0 || box[2][0] != 0 || box[2][1] != 0)) {
            triclinic = true;
            compile();
            forceRebuild = true;
        }
        SpherocylinderForceImpl::checkPeriodicBox(box, maxLength+maxDiameter);
    }
    if (numRods < 2)
        return 0.0;
    if (box[0] != lastBox[0] || box[1] != lastBox[1] || box[2] != lastBox[2]) {
        updateCells();
        forceRebuild = true;
    }
    int threads = cc.getNumThreadBlocks()*ComputeContext::ThreadBlockSize;
    while (true) {
        prepareKernel->setArg(7, forceRebuild ? 1 : 0);
        prepareKernel->execute(numRods);
        clearKernel->execute(tableSize);
        assignKernel->execute(numRods*samplesPerRod);
        findKernel->execute(numRods*samplesPerRod);
        finishKernel->execute(1);
        flags.download(hostFlags);
        if (hostFlags[FLAG_NOT_FINITE]) {
            int rod = hostFlags[FLAG_BAD_ROD];
            hostFlags.assign(NUM_FLAGS, 0);
            flags.upload(hostFlags);
            stringstream msg;
            msg << "SpherocylinderForce: position of a cap centre of rod " << rod << " (particle " << end1[rod] << " or "
                << end2[rod] << ") is not finite";
            throw OpenMMException(msg.str());
        }
        if (hostFlags[FLAG_REBUILT])
            numBuilds++;
        numPairs = hostFlags[FLAG_PAIR_COUNT];
        if (hostFlags[FLAG_LENGTH_EXCEEDED]) {
            // A rod is longer than the grid was made for: plan again.
            hostFlags.assign(NUM_FLAGS, 0);
            flags.upload(hostFlags);
            plan(context);
            if (needsCompile)
                compile();
            updateCells();
            forceRebuild = true;
            continue;
        }
        if (numPairs <= maxPairs)
            break;
        // The list overflowed: grow it and build again.
        numGrowths++;
        maxPairs = (int) (1.2*numPairs)+64;
        pairs.resize(maxPairs);
        findKernel->setArg(singleDiameter ? 5 : 6, pairs);
        findKernel->setArg(singleDiameter ? 6 : 7, maxPairs);
        for (ComputeKernel* kernel : {&forceKernel, &forceEnergyKernel}) {
            (*kernel)->setArg(0, pairs);
            (*kernel)->setArg(2, maxPairs);
        }
        forceRebuild = true;
    }
    if (includeEnergy || genericEnergy)
        forceEnergyKernel->execute(threads);
    else
        forceKernel->execute(threads);
    return 0.0;
}
