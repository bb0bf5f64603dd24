#ifndef OPENMM_SC_SPHEROCYLINDER_CONTACT_FINDER_H_
#define OPENMM_SC_SPHEROCYLINDER_CONTACT_FINDER_H_

#include "SpherocylinderForce.h"
#include "openmm/Vec3.h"
#include <vector>

namespace OpenMMSC {

/** One contact between rods i and j, in double precision. */
struct RodPairContact {
    int rodI, rodJ;
    /** Backbone parameters of the contact location from the rod centres (nm). */
    double s, t;
    /** Backbone parameters of the true closest point (nm). */
    double sClosest, tClosest;
    /** The overlap delta = d_ij - r (nm) and the energy (k_n/2) delta^2 (kJ/mol). */
    double overlap, energy;
    /** Fractions along end1 -> end2 at which the contact acts on i and on j (the lever rule). */
    double weightI, weightJ;
    /** The unit normal r/|r|, pointing from j to i. */
    OpenMM::Vec3 normal;
    /** The centre-of-mass separation R_i - R_j, minimum image (nm). */
    OpenMM::Vec3 separation;
    /** Conservative forces on the cap centres p_i, q_i, p_j, q_j (kJ/mol/nm); the exact gradient. */
    OpenMM::Vec3 endForces[4];
    /** End flags of i and j: -1 at the first cap (end1), +1 at the second (end2), 0 a side contact. */
    int endFlagI, endFlagJ;
    /** The net conservative force on rod i from rod j (kJ/mol/nm). */
    OpenMM::Vec3 forceOnI() const {
        return endForces[0] + endForces[1];
    }
};

/**
 * Finds the overlapping pairs of rods and evaluates each with
 * SpherocylinderGeometry. Candidates come from a Verlet list of the pairs
 * whose backbones lie within d_ij + skin of each other; it is built with a
 * cell list over the rod centres (cells at least l_max + d_max + skin wide, a
 * bounding-sphere test first) and rebuilt only when the box changes other than
 * by an isotropic rescaling lambda, or some cap centre has moved more than half
 * the remaining skin, (skin - |1 - lambda| (d_max + skin))/2, from the rescaled
 * configuration of the last build. It is shared by the
 * Reference kernel and by SpherocylinderForce::findContacts(), so the project
 * has one contact routine.
 */
class OPENMM_EXPORT_SC SpherocylinderContactFinder {
public:
    /** A closest point within this fraction of the half length from an end counts as clamped there. */
    static const double END_TOLERANCE;
    /**
     * @param force  the force whose rods and parameters are copied
     */
    explicit SpherocylinderContactFinder(const SpherocylinderForce& force);
    /**
     * Set the Verlet skin: the margin beyond d_ij within which pairs are listed.
     *
     * @param skin  the skin (nm), not negative; 0 rebuilds the list at every call
     */
    void setSkin(double skin);
    /** The number of times the Verlet list has been built. */
    long long getNumListBuilds() const {
        return numListBuilds;
    }
    /**
     * Find every contact (r < d_ij) at the given positions.
     *
     * @param positions    positions of all particles (nm)
     * @param boxVectors   periodic box vectors in reduced form (nm); ignored unless the force is periodic
     * @param[out] contacts  the contacts, with rodI < rodJ
     */
    void findContacts(const std::vector<OpenMM::Vec3>& positions, const OpenMM::Vec3* boxVectors, std::vector<RodPairContact>& contacts) const;
    /** Copy the changeable parameters (diameters, k_n, threshold) from a force with the same rods. */
    void updateParameters(const SpherocylinderForce& force);
    const std::vector<int>& getEnd1() const {
        return end1;
    }
    const std::vector<int>& getEnd2() const {
        return end2;
    }
private:
    bool listIsStale(const OpenMM::Vec3* box) const;
    void buildNeighbourList(const OpenMM::Vec3* box, double reach) const;
    void evaluatePair(int i, int j, const OpenMM::Vec3& shift, std::vector<RodPairContact>& contacts) const;
    std::vector<int> end1, end2;
    std::vector<double> diameter;
    double springConstant, sin2Threshold;
    bool periodic;
    // Per-call scratch: cap centres with end2 moved to end1's image.
    mutable std::vector<OpenMM::Vec3> capStart, capEnd, centre;
    mutable std::vector<double> halfLength;
    // The Verlet list and the configuration it was built for.
    double skin;
    mutable std::vector<std::pair<int, int> > neighbourPairs;
    mutable std::vector<OpenMM::Vec3> listStart, listEnd;
    mutable OpenMM::Vec3 listBox[3];
    mutable bool listValid;
    mutable long long numListBuilds;
};

} // namespace OpenMMSC

#endif
