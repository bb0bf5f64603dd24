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
#include <limits>
#include <set>
#include <sstream>

using namespace OpenMMSC;
using namespace OpenMM;
using namespace std;

namespace {

/** Slots of the flags array (the same numbers as in spherocylinder.cc). */
const int FLAG_REBUILD = 0, FLAG_PAIR_COUNT = 1, FLAG_LENGTH_EXCEEDED = 2, FLAG_REBUILT = 3, FLAG_NOT_FINITE = 4, FLAG_BAD_ROD = 5;
const int NUM_FLAGS = 8;
/**
 * The default skin (NeighborListSkin unset): AUTO_SKIN_PER_LENGTH times the longest rod length (nm), at least
 * AUTO_SKIN_MIN times the largest diameter. A rod turning by an angle moves its caps in proportion to its
 * length, so long rods need a wider skin for the same rebuild rate (l/d = 40: 1.5 d_max; up to l/d = 13.3: 0.5 d_max).
 */
const double AUTO_SKIN_PER_LENGTH = 0.0375, AUTO_SKIN_MIN = 0.5;
/** Threads of the one block that finds the two largest rod displacements (a power of two). */
const int CHECK_BLOCK = 64;
/** Threads of the one block that sums the cell counts of the hash table (a power of two, at most the table's 1024). */
const int SCAN_BLOCK = 256;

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

/** Whether a comma-separated GenericKernel property lists an option (or "all"). */
bool listsOption(const string& value, const string& option) {
    string text = ","+value+",";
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

/** Runs at the end of each force evaluation: waits for the flags of the last build and acts on them. */
class CommonCalcSpherocylinderForceKernel::FlagCheck : public ComputeContext::ForcePostComputation {
public:
    FlagCheck(CommonCalcSpherocylinderForceKernel& owner) : owner(owner) {
    }
    double computeForceAndEnergy(bool includeForces, bool includeEnergy, int groups) {
        owner.checkFlags();
        return 0.0;
    }
private:
    CommonCalcSpherocylinderForceKernel& owner;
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
        flagsPending(false), forceRebuild(true), hasVirial(false), numRods(0), samplesPerRod(1), tableSize(0), maxPairs(0), numBuilds(0), numGrowths(0), numPairs(0) {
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
    triclinic = false;  // compiled for a triclinic box once the box is triclinic (execute)
    string generic = force.getKernelProperty("GenericKernel");
    genericTriclinic = listsOption(generic, "triclinic");
    genericDamping = listsOption(generic, "damping");
    genericDiameter = listsOption(generic, "diameter");
    genericEnergy = listsOption(generic, "energy");
    singleGeometry = (cc.getUseMixedPrecision() && force.getKernelProperty("MixedGeometry") == "single");
    string skinText = force.getKernelProperty("NeighborListSkin");
    autoSkin = skinText.empty();
    skinFraction = (autoSkin ? AUTO_SKIN_MIN : atof(skinText.c_str()));
    string cellsText = force.getKernelProperty("NeighborListCells");
    cellReach = (cellsText.empty() ? 1 : atoi(cellsText.c_str()));
    rebuildEach = (force.getKernelProperty("NeighborListRebuild") == "each");
    bool doubleGeometry = (cc.getUseDoublePrecision() || (cc.getUseMixedPrecision() && !singleGeometry));
    extendedForces = (force.getKernelProperty("ForceAccumulation") != "fixed" && doubleGeometry);
    string axial = force.getKernelProperty("AxialForce");
    // OpenMM's OpenCL platform rounds each particle's force to float in mixed precision: there the axial part is
    // removed by default (see SpherocylinderForce::setKernelProperty).
    bool floatForces = (cc.getUseMixedPrecision() && getPlatform().getName() == "OpenCL");
    removeAxial = extendedForces && (axial == "remove" || (axial.empty() && floatForces));

    // Where each cap centre comes from: two real particles and the weights of its TwoParticleAverageSite (in
    // double); a real cap is (itself, itself, 1, 0); any other virtual site is itself with weight 1, and OpenMM
    // hands its force on. SpherocylinderForceImpl has checked that damping has velocities for every cap.
    capParticles.assign(4*numRods, 0);
    capWeights.assign(4*numRods, 0.0);
    for (int i = 0; i < numRods; i++)
        for (int end = 0; end < 2; end++) {
            int p = (end == 0 ? end1[i] : end2[i]);
            int a = p, b = p;
            double wa = 1.0, wb = 0.0;
            if (system.isVirtualSite(p)) {
                const TwoParticleAverageSite* site = dynamic_cast<const TwoParticleAverageSite*>(&system.getVirtualSite(p));
                if (site != NULL && !system.isVirtualSite(site->getParticle(0)) && !system.isVirtualSite(site->getParticle(1))) {
                    a = site->getParticle(0);
                    b = site->getParticle(1);
                    wa = site->getWeight(0);
                    wb = site->getWeight(1);
                }
            }
            capParticles[4*i+2*end] = a;
            capParticles[4*i+2*end+1] = b;
            capWeights[4*i+2*end] = wa;
            capWeights[4*i+2*end+1] = wb;
        }
    bool mixedIsDouble = (cc.getUseDoublePrecision() || cc.getUseMixedPrecision());
    int n = max(numRods, 1);
    rodSources.initialize<mm_int4>(cc, n, "rodSources");
    if (mixedIsDouble) {
        rodOrigin.initialize<mm_double4>(cc, n, "rodOrigin");
        rodOffset.initialize<mm_double4>(cc, n, "rodOffset");
        rodCentre.initialize<mm_double4>(cc, n, "rodCentre");
        buildPositions.initialize<mm_double4>(cc, 2*n, "rodBuildPositions");
        rodMoved.initialize<double>(cc, n, "rodMoved");
    }
    else {
        rodOrigin.initialize<mm_float4>(cc, n, "rodOrigin");
        rodOffset.initialize<mm_float4>(cc, n, "rodOffset");
        rodCentre.initialize<mm_float4>(cc, n, "rodCentre");
        buildPositions.initialize<mm_float4>(cc, 2*n, "rodBuildPositions");
        rodMoved.initialize<float>(cc, n, "rodMoved");
    }
    // w_a + w_b - 1 per cap, in long double; an affine average (within 4 ulp of 1) gets exactly 0, so that a cap
    // centre is x_a + w_b (x_b - x_a) and keeps its digits far from the origin.
    vector<double> excess(2*n, 0.0);
    for (int i = 0; i < 2*numRods; i++) {
        long double sum = (long double) capWeights[2*i] + (long double) capWeights[2*i+1] - 1.0L;
        excess[i] = (fabsl(sum) <= 4*numeric_limits<double>::epsilon() ? 0.0 : (double) sum);
    }
    if (doubleGeometry) {
        rodWeightExcess.initialize<mm_double2>(cc, n, "rodWeightExcess");
        vector<mm_double2> e(n);
        for (int i = 0; i < n; i++)
            e[i] = mm_double2(excess[2*i], excess[2*i+1]);
        rodWeightExcess.upload(e);
    }
    else {
        rodWeightExcess.initialize<mm_float2>(cc, n, "rodWeightExcess");
        vector<mm_float2> e(n);
        for (int i = 0; i < n; i++)
            e[i] = mm_float2(excess[2*i], excess[2*i+1]);
        rodWeightExcess.upload(e);
    }
    if (doubleGeometry) {
        rodAxis.initialize<mm_double4>(cc, n, "rodAxis");
        rodDiameter.initialize<double>(cc, n, "rodDiameter");
        vector<mm_double4> w(n, mm_double4(0, 0, 0, 0));
        for (int i = 0; i < numRods; i++)
            w[i] = mm_double4(capWeights[4*i], capWeights[4*i+1], capWeights[4*i+2], capWeights[4*i+3]);
        rodWeights.initialize<mm_double4>(cc, n, "rodWeights");
        rodWeights.upload(w);
    }
    else {
        rodAxis.initialize<mm_float4>(cc, n, "rodAxis");
        rodDiameter.initialize<float>(cc, n, "rodDiameter");
        vector<mm_float4> w(n, mm_float4(0, 0, 0, 0));
        for (int i = 0; i < numRods; i++)
            w[i] = mm_float4(capWeights[4*i], capWeights[4*i+1], capWeights[4*i+2], capWeights[4*i+3]);
        rodWeights.initialize<mm_float4>(cc, n, "rodWeights");
        rodWeights.upload(w);
    }
    if (extendedForces) {
        vector<long long> zeros(3*cc.getPaddedNumAtoms(), 0);
        highForces.initialize<long long>(cc, zeros.size(), "rodForceHighWords");
        lowForces.initialize<long long>(cc, zeros.size(), "rodForceLowWords");
        highForces.upload(zeros);
        lowForces.upload(zeros);
        planForceGroups(system);
        forceGroupArray.initialize<mm_int4>(cc, max(1, (int) forceGroups.size()), "rodForceGroups");
    }
    // One slot of 9 per thread of the pair kernel; slots of threads that never run stay zero.
    int virialSlots = 9*cc.getNumThreadBlocks()*ComputeContext::ThreadBlockSize;
    if (mixedIsDouble) {
        virialBuffer.initialize<double>(cc, virialSlots, "rodVirial");
        virialBuffer.upload(vector<double>(virialSlots, 0.0));
    }
    else {
        virialBuffer.initialize<float>(cc, virialSlots, "rodVirial");
        virialBuffer.upload(vector<float>(virialSlots, 0.0f));
    }
    flags.initialize<int>(cc, NUM_FLAGS, "rodFlags");
    hostFlags.assign(NUM_FLAGS, 0);
    downloadedFlags.assign(NUM_FLAGS, 0);
    flags.upload(hostFlags);
    flagsEvent = cc.createEvent();
    uploadIndices();
    setParameters(force);
    info = new ForceInfo(force);
    cc.addForce(info);
    cc.addReorderListener(new ReorderListener(*this));
    cc.addPostComputation(new FlagCheck(*this));
}

void CommonCalcSpherocylinderForceKernel::planForceGroups(const System& system) {
    // Every particle the kernel puts forces on belongs to one group: the two particles both caps of a rod come
    // from, when no other rod uses them (with a flag when the System constrains their distance), or itself.
    map<int, int> uses;
    for (int i = 0; i < numRods; i++) {
        set<int> mine(capParticles.begin()+4*i, capParticles.begin()+4*i+4);
        for (int p : mine)
            uses[p]++;
    }
    set<pair<int, int> > constrained;
    for (int c = 0; c < system.getNumConstraints(); c++) {
        int p1, p2;
        double distance;
        system.getConstraintParameters(c, p1, p2, distance);
        constrained.insert(make_pair(min(p1, p2), max(p1, p2)));
    }
    forceGroups.clear();
    set<int> grouped;
    for (int i = 0; i < numRods; i++) {
        const int* v = &capParticles[4*i];
        if (v[0] == v[2] && v[1] == v[3] && v[0] != v[1] && uses[v[0]] == 1 && uses[v[1]] == 1) {
            bool bond = (constrained.count(make_pair(min(v[0], v[1]), max(v[0], v[1]))) > 0);
            forceGroups.push_back(mm_int4(v[0], v[1], bond ? 1 : 0, 0));
            grouped.insert(v[0]);
            grouped.insert(v[1]);
        }
    }
    for (auto& use : uses)
        if (grouped.count(use.first) == 0)
            forceGroups.push_back(mm_int4(use.first, -1, 0, 0));
}

void CommonCalcSpherocylinderForceKernel::uploadIndices() {
    if (numRods == 0)
        return;
    const vector<int>& order = cc.getAtomIndex();
    vector<int> current(order.size());
    for (int i = 0; i < (int) order.size(); i++)
        current[order[i]] = i;
    vector<mm_int4> atoms(numRods);
    for (int i = 0; i < numRods; i++) {
        const int* v = &capParticles[4*i];
        atoms[i] = mm_int4(current[v[0]], current[v[1]], current[v[2]], current[v[3]]);
    }
    rodSources.upload(atoms);
    if (extendedForces && !forceGroups.empty()) {
        vector<mm_int4> groups(forceGroups.size());
        for (size_t g = 0; g < forceGroups.size(); g++) {
            const mm_int4& f = forceGroups[g];
            groups[g] = mm_int4(current[f.x], f.y < 0 ? -1 : current[f.y], f.z, 0);
        }
        forceGroupArray.upload(groups);
    }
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
        if (rodAxis.getElementSize() == sizeof(mm_double4))
            rodDiameter.upload(diameters);
        else
            rodDiameter.upload(vector<float>(diameters.begin(), diameters.end()));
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
    skin = (autoSkin ? max(AUTO_SKIN_MIN*maxDiameter, AUTO_SKIN_PER_LENGTH*maxLength) : skinFraction*maxDiameter);
    double reach = maxDiameter+skin;
    int samples = (halfLengthLimit > 0 ? (int) ceil(2*halfLengthLimit/(2*reach))+1 : 1);
    double spacing = (samples > 1 ? 2*halfLengthLimit/(samples-1) : 0.0);
    double radius = reach+spacing;
    prefilter2 = pow(radius*(1+5e-4)+1e-9, 2);
    // Samples within `radius` are at most cellReach cells apart along each direction.
    cellWidth = (radius*(1+1e-3)+2e-9)/cellReach;
    int newTable = max(1024, SCAN_BLOCK);
    while (newTable < 2*numRods*samples)
        newTable *= 2;
    if (samples != samplesPerRod || newTable != tableSize || !sampleRank.isInitialized()) {
        samplesPerRod = samples;
        tableSize = newTable;
        if (cellCount.isInitialized()) {
            cellCount.resize(tableSize);
            cellStart.resize(tableSize);
            sampleRank.resize(max(1, numRods*samplesPerRod));
            sampleCell.resize(max(1, numRods*samplesPerRod));
            samplePos.resize(max(1, numRods*samplesPerRod));
            sortedCell.resize(max(1, numRods*samplesPerRod));
            sortedPos.resize(max(1, numRods*samplesPerRod));
        }
        else {
            int numSamples = max(1, numRods*samplesPerRod);
            cellCount.initialize<int>(cc, tableSize, "rodCellCount");
            cellStart.initialize<int>(cc, tableSize, "rodCellStart");
            sampleRank.initialize<int>(cc, numSamples, "rodSampleRank");
            sampleCell.initialize<mm_int4>(cc, numSamples, "rodSampleCell");
            sortedCell.initialize<mm_int4>(cc, numSamples, "rodSortedCell");
            if (cc.getUseDoublePrecision() || cc.getUseMixedPrecision()) {
                samplePos.initialize<mm_double4>(cc, numSamples, "rodSamplePositions");
                sortedPos.initialize<mm_double4>(cc, numSamples, "rodSortedPositions");
            }
            else {
                samplePos.initialize<mm_float4>(cc, numSamples, "rodSamplePositions");
                sortedPos.initialize<mm_float4>(cc, numSamples, "rodSortedPositions");
            }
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
    defines["CELL_REACH"] = cc.intToString(cellReach);
    defines["CHECK_BLOCK"] = cc.intToString(CHECK_BLOCK);
    defines["SCAN_BLOCK"] = cc.intToString(SCAN_BLOCK);
    if (rebuildEach)
        defines["REBUILD_EACH"] = "1";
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
    if (extendedForces) {
        defines["EXTENDED_FORCES"] = "1";
        defines["NUM_FORCE_GROUPS"] = cc.intToString(forceGroups.size());
        if (removeAxial)
            defines["REMOVE_AXIAL"] = "1";
    }
    ComputeProgram program = cc.compileProgram(CommonSpherocylinderKernelSources::spherocylinder, defines);
    prepareKernel = program->createKernel("prepareRods");
    clearKernel = program->createKernel("clearCells");
    if (!rebuildEach)
        checkKernel = program->createKernel("checkDisplacements");
    assignKernel = program->createKernel("assignSamples");
    scanKernel = program->createKernel("scanCells");
    scatterKernel = program->createKernel("scatterSamples");
    findKernel = program->createKernel("findPairs");
    finishKernel = program->createKernel("finishBuild");
    forceKernel = program->createKernel("computeForces");
    forceEnergyKernel = program->createKernel("computeForcesAndEnergy");
    energyKernel = program->createKernel("computeEnergy");
    if (extendedForces)
        finishForcesKernel = program->createKernel("finishForces");
    ArrayInterface& correction = (cc.getUseMixedPrecision() ? cc.getPosqCorrection() : cc.getPosq());
    // Each kernel's arguments in order; the positions of those set later are recorded in args.
    int count = 0;
    auto array = [&count](ComputeKernel& kernel, ArrayInterface& value) {
        kernel->addArg(value);
        return count++;
    };
    auto later = [&count](ComputeKernel& kernel, int number) {
        for (int i = 0; i < number; i++)
            kernel->addArg();
        count += number;
        return count-number;
    };

    count = 0;
    for (ArrayInterface* a : std::initializer_list<ArrayInterface*>{&cc.getPosq(), &correction, &rodSources, &rodWeights, &rodWeightExcess, &rodOrigin, &rodOffset, &rodCentre, &rodAxis,
                              &buildPositions, &flags, &rodMoved})
        array(prepareKernel, *a);
    args.prepareRebuild = later(prepareKernel, 1);
    args.prepareBox = later(prepareKernel, 5);

    clearKernel->addArg(cellCount);
    clearKernel->addArg(flags);
    if (!rebuildEach) {
        checkKernel->addArg(rodMoved);
        checkKernel->addArg(flags);
    }

    count = 0;
    for (ArrayInterface* a : std::initializer_list<ArrayInterface*>{&rodCentre, &rodAxis, &buildPositions, &cellCount, &sampleRank, &sampleCell, &samplePos, &flags})
        array(assignKernel, *a);
    args.assignCells = later(assignKernel, 1);
    args.assignWidth = later(assignKernel, 1);
    args.assignBox = later(assignKernel, 5);

    count = 0;
    array(findKernel, rodCentre);
    array(findKernel, rodAxis);
    if (!singleDiameter)
        array(findKernel, rodDiameter);
    array(findKernel, cellCount);
    array(findKernel, cellStart);
    array(findKernel, sortedCell);
    array(findKernel, sortedPos);
    args.findPairs = array(findKernel, pairs);
    args.findMaxPairs = later(findKernel, 1);
    array(findKernel, flags);
    args.findCells = later(findKernel, 1);
    args.findWidth = later(findKernel, 1);
    args.findPrefilter = later(findKernel, 1);
    args.findHalfShell = later(findKernel, 1);
    args.findBox = later(findKernel, 5);

    for (ArrayInterface* a : std::initializer_list<ArrayInterface*>{&cellCount, &cellStart, &flags})
        scanKernel->addArg(*a);
    for (ArrayInterface* a : std::initializer_list<ArrayInterface*>{&sampleCell, &samplePos, &sampleRank, &cellStart, &sortedCell, &sortedPos, &flags})
        scatterKernel->addArg(*a);
    scatterKernel->addArg();  // the cells, set in updateCells()
    finishKernel->addArg(flags);

    for (ComputeKernel* kernel : {&forceKernel, &forceEnergyKernel, &energyKernel}) {
        count = 0;
        args.forcePairs = array(*kernel, pairs);
        array(*kernel, flags);
        args.forceMaxPairs = later(*kernel, 1);
        for (ArrayInterface* a : std::initializer_list<ArrayInterface*>{&rodOrigin, &rodOffset, &rodAxis})
            array(*kernel, *a);
        if (!singleDiameter)
            array(*kernel, rodDiameter);
        if (damping)
            array(*kernel, cc.getVelm());
        array(*kernel, rodSources);
        array(*kernel, rodWeights);
        if (extendedForces) {
            array(*kernel, highForces);
            array(*kernel, lowForces);
        }
        else
            array(*kernel, cc.getLongForceBuffer());
        array(*kernel, cc.getEnergyBuffer());
        array(*kernel, virialBuffer);
        args.forceBox = later(*kernel, 5);
    }
    if (extendedForces)
        for (ArrayInterface* a : std::initializer_list<ArrayInterface*>{&cc.getLongForceBuffer(), &highForces, &lowForces,
                                                                       &forceGroupArray, &cc.getPosq(), &correction})
            finishForcesKernel->addArg(*a);
    setPairArgs();
    needsCompile = false;
    for (int k = 0; k < 3; k++)
        lastBox[k] = Vec3();
}

void CommonCalcSpherocylinderForceKernel::setPairArgs() {
    findKernel->setArg(args.findPairs, pairs);
    findKernel->setArg(args.findMaxPairs, maxPairs);
    for (ComputeKernel* kernel : {&forceKernel, &forceEnergyKernel, &energyKernel}) {
        (*kernel)->setArg(args.forcePairs, pairs);
        (*kernel)->setArg(args.forceMaxPairs, maxPairs);
    }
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
    // With more than 2 cellReach cells along every periodic direction, no two cell offsets name the same cell
    // and each pair of samples need be looked at from one side only (the half shell).
    bool halfShell = true;
    for (int k = 0; k < 3; k++) {
        numCells[k] = (periodic ? max(1, min(1 << 20, (int) floor(faceWidth(box, k)/cellWidth))) : 1);
        if (periodic && numCells[k] <= 2*cellReach)
            halfShell = false;
    }
    findKernel->setArg(args.findHalfShell, halfShell ? 1 : 0);
    // A periodic grid that fits the table is stored densely (w = 1: slot = cell index), else hashed.
    bool dense = periodic && (long long) numCells[0]*numCells[1]*numCells[2] <= tableSize;
    mm_int4 cells(numCells[0], numCells[1], numCells[2], dense ? 1 : 0);
    assignKernel->setArg(args.assignCells, cells);
    scatterKernel->setArg(7, cells);
    findKernel->setArg(args.findCells, cells);
    if (cc.getUseDoublePrecision() || cc.getUseMixedPrecision()) {
        assignKernel->setArg(args.assignWidth, cellWidth);
        findKernel->setArg(args.findWidth, cellWidth);
        findKernel->setArg(args.findPrefilter, prefilter2);
    }
    else {
        assignKernel->setArg(args.assignWidth, (float) cellWidth);
        findKernel->setArg(args.findWidth, (float) cellWidth);
        findKernel->setArg(args.findPrefilter, (float) prefilter2);
    }
    setBoxArgs(prepareKernel, args.prepareBox);
    setBoxArgs(assignKernel, args.assignBox);
    setBoxArgs(findKernel, args.findBox);
    for (ComputeKernel* kernel : {&forceKernel, &forceEnergyKernel, &energyKernel})
        setBoxArgs(*kernel, args.forceBox);
    for (int k = 0; k < 3; k++)
        lastBox[k] = box[k];
}

double CommonCalcSpherocylinderForceKernel::execute(ContextImpl& context, bool includeForces, bool includeEnergy) {
    if (!(includeForces || includeEnergy))
        return 0.0;
    // The kernel computes the virial with the forces (with fewer than two rods it stays zero).
    hasVirial = includeForces;
    if (numRods == 0)
        return 0.0;
    ContextSelector selector(cc);
    // A rectangular box gets the rectangular program; a box that becomes triclinic (a shear) recompiles once.
    Vec3 box[3];
    cc.getPeriodicBoxVectors(box[0], box[1], box[2]);
    if (periodic && !triclinic && (box[1][0] != 0 || box[2][0] != 0 || box[2][1] != 0)) {
        triclinic = true;
        needsCompile = true;
    }
    if (!hasPlanned) {
        plan(context);
        forceRebuild = true;
    }
    if (needsCompile) {
        compile();
        forceRebuild = true;
    }
    if (periodic)
        SpherocylinderForceImpl::checkPeriodicBox(box, maxLength+maxDiameter);
    if (numRods < 2)
        return 0.0;
    if (box[0] != lastBox[0] || box[1] != lastBox[1] || box[2] != lastBox[2]) {
        updateCells();
        forceRebuild = true;
    }
    prepareKernel->setArg(args.prepareRebuild, forceRebuild ? 1 : 0);
    prepareKernel->execute(numRods);
    if (!rebuildEach)
        checkKernel->execute(CHECK_BLOCK, CHECK_BLOCK);
    // The kernel loops over the table: a few thread blocks do, also when it returns at once (no rebuild).
    clearKernel->execute(min(tableSize, cc.getNumThreadBlocks()*ComputeContext::ThreadBlockSize));
    assignKernel->execute(numRods*samplesPerRod);
    scanKernel->execute(SCAN_BLOCK, SCAN_BLOCK);
    scatterKernel->execute(numRods*samplesPerRod);
    findKernel->execute(numRods*samplesPerRod);
    finishKernel->execute(1);
    forceRebuild = false;
    // The flags come back while the pair kernel runs; FlagCheck looks at them at the end of the evaluation.
    flags.download(&downloadedFlags[0], false);
    flagsEvent->enqueue();
    flagsPending = true;
    int threads = cc.getNumThreadBlocks()*ComputeContext::ThreadBlockSize;
    if (!includeForces)
        energyKernel->execute(threads);
    else if (includeEnergy || genericEnergy)
        forceEnergyKernel->execute(threads);
    else
        forceKernel->execute(threads);
    if (includeForces && extendedForces && !forceGroups.empty())
        finishForcesKernel->execute(forceGroups.size());
    return 0.0;
}

void CommonCalcSpherocylinderForceKernel::checkFlags() {
    if (!flagsPending)
        return;
    ContextSelector selector(cc);
    flagsEvent->wait();
    flagsPending = false;
    const vector<int>& f = downloadedFlags;
    if (f[FLAG_NOT_FINITE] || f[FLAG_LENGTH_EXCEEDED]) {
        hostFlags.assign(NUM_FLAGS, 0);
        hostFlags[FLAG_PAIR_COUNT] = f[FLAG_PAIR_COUNT];
        flags.upload(hostFlags);
    }
    if (f[FLAG_NOT_FINITE]) {
        int rod = f[FLAG_BAD_ROD];
        stringstream msg;
        msg << "SpherocylinderForce: position of a cap centre of rod " << rod << " (particle " << end1[rod] << " or "
            << end2[rod] << ") is not finite";
        throw OpenMMException(msg.str());
    }
    if (f[FLAG_REBUILT])
        numBuilds++;
    numPairs = f[FLAG_PAIR_COUNT];
    if (f[FLAG_LENGTH_EXCEEDED]) {
        // A rod is longer than the grid was made for: plan again, and evaluate the forces again.
        hasPlanned = false;
        forceRebuild = true;
        cc.setForcesValid(false);
        return;
    }
    if (numPairs > maxPairs) {
        // The list overflowed: grow it, build it again and evaluate the forces again.
        numGrowths++;
        maxPairs = (int) (1.2*numPairs)+64;
        pairs.resize(maxPairs);
        setPairArgs();
        forceRebuild = true;
        cc.setForcesValid(false);
    }
}

void CommonCalcSpherocylinderForceKernel::getVirial(Vec3* virial) {
    if (!hasVirial)
        throw OpenMMException("SpherocylinderForce: getVirial needs a force evaluation in this Context first "
                              "(getState with forces)");
    ContextSelector selector(cc);
    int size = virialBuffer.getSize();
    vector<double> slots(size);
    if (virialBuffer.getElementSize() == sizeof(double))
        virialBuffer.download(slots);
    else {
        vector<float> single(size);
        virialBuffer.download(single);
        slots.assign(single.begin(), single.end());
    }
    for (int a = 0; a < 3; a++)
        virial[a] = Vec3();
    for (int slot = 0; slot < size; slot += 9)
        for (int a = 0; a < 3; a++)
            virial[a] += Vec3(slots[slot+3*a], slots[slot+3*a+1], slots[slot+3*a+2]);
}

void CommonCalcSpherocylinderForceKernel::getNeighborListStatistics(int& builds, int& growths, int& pairCount) {
    builds = numBuilds;
    growths = numGrowths;
    pairCount = numPairs;
}
