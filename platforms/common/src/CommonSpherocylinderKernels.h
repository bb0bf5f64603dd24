#ifndef OPENMM_SC_COMMON_SPHEROCYLINDER_KERNELS_H_
#define OPENMM_SC_COMMON_SPHEROCYLINDER_KERNELS_H_

#include "SpherocylinderKernels.h"
#include "openmm/common/ComputeArray.h"
#include "openmm/common/ComputeContext.h"
#include "openmm/common/ComputeEvent.h"
#include "openmm/common/ComputeKernel.h"
#include <map>
#include <string>
#include <vector>

namespace OpenMMSC {

/**
 * SpherocylinderForce on OpenMM's common compute framework: one kernel source
 * (kernels/spherocylinder.cc) that OpenMM compiles for OpenCL and for CUDA.
 *
 * Per force evaluation it places each rod's cap centres from the particles
 * behind them (in double weights), rebuilds the rod neighbour list on the
 * device when the two largest rod displacements since the last build add up
 * to more than the skin (NeighborListRebuild "pair"; "each": when some cap has
 * moved more than half the skin) or the box has changed, and evaluates every
 * listed pair; the forces go to the particles the caps are placed from. The
 * list samples each backbone at points at most 2 (d_max + skin) apart, hashes
 * the samples into cells of the search radius / NeighborListCells, and looks
 * at each pair of samples in nearby cells once (a half shell of cell offsets
 * where the periodic box has room). Forces accumulate in
 * OpenMM's fixed-point force buffer, in mixed and double precision with a
 * second word for the remainder (see SpherocylinderForce::setKernelProperty).
 * The program is compiled for the scene: periodic or not, triclinic or not,
 * damping, one diameter or several, the near-parallel band on or off.
 *
 * The neighbour list's flags (rebuilt, pair count, errors) are downloaded
 * without blocking after the build; a ForcePostComputation waits for them at
 * the end of the force evaluation and, when the list overflowed or a rod grew
 * longer than planned, enlarges it and marks the forces invalid so that
 * OpenMM evaluates them again.
 *
 * Tuning knobs are SpherocylinderForce kernel properties: NeighborListSkin,
 * NeighborListCells, NeighborListRebuild, GenericKernel, MixedGeometry,
 * ForceAccumulation, AxialForce.
 */
class CommonCalcSpherocylinderForceKernel : public CalcSpherocylinderForceKernel {
public:
    CommonCalcSpherocylinderForceKernel(std::string name, const OpenMM::Platform& platform, OpenMM::ComputeContext& cc);
    ~CommonCalcSpherocylinderForceKernel();
    void initialize(const OpenMM::System& system, const SpherocylinderForce& force);
    double execute(OpenMM::ContextImpl& context, bool includeForces, bool includeEnergy);
    void copyParametersToContext(OpenMM::ContextImpl& context, const SpherocylinderForce& force);
    void getNeighborListStatistics(int& numBuilds, int& numGrowths, int& numPairs);
    /** The virial of the last evaluation with forces: the pair kernel's per-thread sums, added up here (kJ/mol). */
    void getVirial(OpenMM::Vec3* virial);
private:
    class ForceInfo;
    class ReorderListener;
    class FlagCheck;
    /** Argument positions recorded when the kernels are created in compile(). */
    struct ArgIndices {
        int prepareRebuild, prepareBox, assignCells, assignWidth, assignBox, findPairs, findMaxPairs, findCells,
            findWidth, findPrefilter, findHalfShell, findBox, forcePairs, forceMaxPairs, forceBox;
    };
    /** Look at the rods (lengths, diameters) and size the neighbour list and the cell grid. */
    void plan(OpenMM::ContextImpl& context);
    void compile();
    /** Copy the rods' diameters and the force's parameters; the program is recompiled at the next evaluation. */
    void setParameters(const SpherocylinderForce& force);
    void updateCells();
    /** Point the list-building and pair kernels at the pair array and its capacity. */
    void setPairArgs();
    void uploadIndices();
    /** Group the particles the kernel puts forces on for finishForces (extended accumulation). */
    void planForceGroups(const OpenMM::System& system);
    void setBoxArgs(OpenMM::ComputeKernel& kernel, int index);
    /** Wait for the flags downloaded after the last build and act on them (FlagCheck calls it). */
    void checkFlags();
    std::string literal(double value) const;
    OpenMM::ComputeContext& cc;
    ForceInfo* info;
    bool hasPlanned, needsCompile, periodic, triclinic, damping, singleDiameter, useBand, singleGeometry, extendedForces, removeAxial;
    bool genericTriclinic, genericDamping, genericDiameter, genericEnergy, flagsPending, forceRebuild, hasVirial;
    bool rebuildEach;  // NeighborListRebuild = "each": the classic test, every cap within half the skin
    bool autoSkin;     // NeighborListSkin unset: the skin follows the rods' length (plan)
    int cellReach;     // NeighborListCells: the cells are the search radius / cellReach wide
    int numRods, samplesPerRod, tableSize, maxPairs, numBuilds, numGrowths, numPairs;
    double springConstant, dampingCoefficient, sin2Threshold, skinFraction, skin, maxLength, maxDiameter, halfLengthLimit;
    double cellWidth, prefilter2;
    OpenMM::Vec3 lastBox[3];
    int numCells[3];
    ArgIndices args;
    std::vector<int> end1, end2;
    std::vector<double> diameters;
    std::vector<int> capParticles;     // 4 per rod: end1's two source particles, end2's two
    std::vector<double> capWeights;    // 4 per rod
    std::vector<OpenMM::mm_int4> forceGroups;  // (a, b or -1, constrained, 0): see planForceGroups()
    OpenMM::ComputeArray rodSources, rodWeights, rodWeightExcess, rodOrigin, rodOffset, rodCentre, rodAxis, rodDiameter, buildPositions, flags;
    OpenMM::ComputeArray rodMoved;   // per rod: how far its farther cap is from where it was at the last build
    OpenMM::ComputeArray samplePos;  // per sample: its position at the last build (w: its index along the rod)
    OpenMM::ComputeArray cellStart;  // per hash-table slot: where its samples start in sortedCell and sortedPos
    OpenMM::ComputeArray sortedCell, sortedPos;  // sampleCell and samplePos in slot order
    OpenMM::ComputeArray cellCount, sampleRank, sampleCell, pairs, highForces, lowForces, forceGroupArray;  // per slot / per sample
    OpenMM::ComputeArray virialBuffer;  // 9 mixed per thread of the pair kernel: its sum of f_a D_b
    OpenMM::ComputeKernel scanKernel, scatterKernel;
    OpenMM::ComputeKernel prepareKernel, checkKernel, clearKernel, assignKernel, findKernel, finishKernel, forceKernel, forceEnergyKernel;
    OpenMM::ComputeKernel energyKernel, finishForcesKernel;
    OpenMM::ComputeEvent flagsEvent;
    std::vector<int> hostFlags, downloadedFlags;
};

} // namespace OpenMMSC

#endif
