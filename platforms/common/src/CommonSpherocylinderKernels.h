#ifndef OPENMM_SC_COMMON_SPHEROCYLINDER_KERNELS_H_
#define OPENMM_SC_COMMON_SPHEROCYLINDER_KERNELS_H_

#include "SpherocylinderKernels.h"
#include "openmm/common/ComputeArray.h"
#include "openmm/common/ComputeContext.h"
#include "openmm/common/ComputeKernel.h"
#include <map>
#include <string>
#include <vector>

namespace OpenMMSC {

/**
 * SpherocylinderForce on OpenMM's common compute framework: one kernel source
 * (kernels/spherocylinder.cc) that OpenMM compiles for OpenCL and for CUDA.
 *
 * Per force evaluation it prepares the rods' backbones, rebuilds the rod
 * neighbour list on the device when some cap centre has moved more than half
 * the skin since the last build (or the box has changed), and evaluates every
 * listed pair. Forces accumulate in OpenMM's fixed-point force buffer. The
 * program is compiled for the scene: periodic or not, triclinic or not,
 * damping, one diameter or several, the near-parallel band on or off.
 *
 * Environment variables (for measurements): OPENMM_SC_SKIN sets the skin in
 * units of the largest diameter (default 0.25); OPENMM_SC_GENERIC lists the
 * specialisations to switch off, comma separated, from "triclinic",
 * "damping", "diameter", "energy", or "all"; OPENMM_SC_MIXED_GEOMETRY=single
 * evaluates the pair geometry in single precision in mixed mode.
 */
class CommonCalcSpherocylinderForceKernel : public CalcSpherocylinderForceKernel {
public:
    CommonCalcSpherocylinderForceKernel(std::string name, const OpenMM::Platform& platform, OpenMM::ComputeContext& cc);
    ~CommonCalcSpherocylinderForceKernel();
    void initialize(const OpenMM::System& system, const SpherocylinderForce& force);
    double execute(OpenMM::ContextImpl& context, bool includeForces, bool includeEnergy);
    void copyParametersToContext(OpenMM::ContextImpl& context, const SpherocylinderForce& force);
    /** Statistics of the neighbour list: builds, overflows (growths) and the current number of candidate pairs. */
    int getNumBuilds() const {
        return numBuilds;
    }
    int getNumGrowths() const {
        return numGrowths;
    }
    int getNumPairs() const {
        return numPairs;
    }
private:
    class ForceInfo;
    class ReorderListener;
    /** Look at the rods (lengths, diameters) and size the neighbour list and the cell grid. */
    void plan(OpenMM::ContextImpl& context);
    void compile();
    /** Copy the rods' diameters and the force's parameters; the program is recompiled at the next evaluation. */
    void setParameters(const SpherocylinderForce& force);
    void updateCells();
    void uploadIndices();
    void setBoxArgs(OpenMM::ComputeKernel& kernel, int index);
    std::string literal(double value) const;
    OpenMM::ComputeContext& cc;
    ForceInfo* info;
    bool hasPlanned, needsCompile, periodic, triclinic, damping, singleDiameter, useBand, singleGeometry;
    bool genericTriclinic, genericDamping, genericDiameter, genericEnergy;
    int numRods, samplesPerRod, tableSize, maxPairs, numBuilds, numGrowths, numPairs;
    double springConstant, dampingCoefficient, sin2Threshold, skinFraction, skin, maxLength, maxDiameter, halfLengthLimit;
    double cellWidth, prefilter2;
    OpenMM::Vec3 lastBox[3];
    int numCells[3];
    std::vector<int> end1, end2;
    std::vector<double> diameters;
    std::vector<int> velocityParticles;   // 4 per rod: end1's two source particles, end2's two
    std::vector<double> velocityWeights;  // 4 per rod
    OpenMM::ComputeArray rodEnds, rodCentre, rodAxis, rodDiameter, buildPositions, flags, cellHead, sampleNext, sampleCell, pairs;
    OpenMM::ComputeArray velocityAtomArray, velocityWeightArray;
    OpenMM::ComputeKernel prepareKernel, clearKernel, assignKernel, findKernel, finishKernel, forceKernel, forceEnergyKernel;
    std::vector<int> hostFlags;
};

} // namespace OpenMMSC

#endif
