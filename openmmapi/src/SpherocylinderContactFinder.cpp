#include "internal/SpherocylinderContactFinder.h"
#include "internal/SpherocylinderForceImpl.h"
#include "internal/SpherocylinderGeometry.h"
#include "openmm/OpenMMException.h"
#include <algorithm>
#include <cmath>
#include <sstream>

using namespace OpenMMSC;
using namespace OpenMM;
using namespace std;

const double SpherocylinderContactFinder::END_TOLERANCE = 1e-9;

namespace {

typedef ForwardDual<12> PairDual;

/** The minimum-image separation in a reduced-form (rectangular or triclinic) box. */
Vec3 minimumImage(Vec3 d, const Vec3* box) {
    d -= box[2]*floor(d[2]/box[2][2]+0.5);
    d -= box[1]*floor(d[1]/box[1][1]+0.5);
    d -= box[0]*floor(d[0]/box[0][0]+0.5);
    return d;
}

Vec3T<double> toVec3T(const Vec3& v) {
    return Vec3T<double>(v[0], v[1], v[2]);
}

Vec3T<PairDual> dualPoint(const Vec3& v, int firstVariable) {
    return Vec3T<PairDual>(PairDual::variable(v[0], firstVariable), PairDual::variable(v[1], firstVariable+1),
            PairDual::variable(v[2], firstVariable+2));
}

/** A unit vector normal to the axis a, for rods that cross at distance zero. */
Vec3 crossingNormal(const Vec3& ui, const Vec3& uj) {
    Vec3 n = ui.cross(uj);
    double n2 = n.dot(n);
    if (n2 > 1e-20)
        return n/sqrt(n2);
    Vec3 trial = (fabs(ui[0]) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0));
    n = ui.cross(trial);
    return n/sqrt(n.dot(n));
}

int endFlag(double sClosest, double halfLength) {
    double limit = halfLength*(1.0-SpherocylinderContactFinder::END_TOLERANCE);
    if (sClosest >= limit)
        return 1;
    if (sClosest <= -limit)
        return -1;
    return 0;
}

/**
 * A cell list over rod centres. Cells are at least `width` wide in every
 * direction (the perpendicular distance between cell faces), so two centres
 * closer than `width` lie in the same or in adjacent cells.
 */
class CentreCells {
public:
    CentreCells(const vector<Vec3>& centres, const Vec3* box, double width) {
        int n = centres.size();
        vector<Vec3> fractional(n);
        if (box != NULL)
            periodicFractions(centres, box, width, fractional);
        else
            boundedFractions(centres, width, fractional);
        wraps = (box != NULL);
        cellOf.resize(n);
        vector<int> count(numCells[0]*numCells[1]*numCells[2]+1, 0);
        for (int i = 0; i < n; i++) {
            int c[3];
            for (int k = 0; k < 3; k++)
                c[k] = min(numCells[k]-1, max(0, (int) floor(fractional[i][k]*numCells[k])));
            cellOf[i] = index(c[0], c[1], c[2]);
            count[cellOf[i]+1]++;
        }
        for (size_t c = 1; c < count.size(); c++)
            count[c] += count[c-1];
        cellStart = count;
        members.resize(n);
        for (int i = 0; i < n; i++)
            members[count[cellOf[i]]++] = i;
    }

    /** Call visit(i, j) once for every pair i < j in the same or adjacent cells. */
    template <class Visitor>
    void forEachPair(Visitor& visit) const {
        int total = numCells[0]*numCells[1]*numCells[2];
        vector<int> neighbours;
        for (int cell = 0; cell < total; cell++) {
            if (cellStart[cell] == cellStart[cell+1])
                continue;
            neighbourCells(cell, neighbours);
            for (int a = cellStart[cell]; a < cellStart[cell+1]; a++) {
                int i = members[a];
                for (int other : neighbours)
                    for (int b = cellStart[other]; b < cellStart[other+1]; b++)
                        if (members[b] > i)
                            visit(i, members[b]);
            }
        }
    }

private:
    int index(int x, int y, int z) const {
        return x + numCells[0]*(y + numCells[1]*z);
    }

    void periodicFractions(const vector<Vec3>& centres, const Vec3* box, double width, vector<Vec3>& fractional) {
        double volume = box[0][0]*box[1][1]*box[2][2];
        double faceWidth[3] = {volume/sqrt(box[1].cross(box[2]).dot(box[1].cross(box[2]))),
                               volume/sqrt(box[0].cross(box[2]).dot(box[0].cross(box[2]))),
                               volume/sqrt(box[0].cross(box[1]).dot(box[0].cross(box[1])))};
        for (int k = 0; k < 3; k++)
            numCells[k] = max(1, min(1000, (int) floor(faceWidth[k]/width)));
        limitCellCount(centres.size());
        for (size_t i = 0; i < centres.size(); i++) {
            Vec3 r = centres[i];
            double fc = r[2]/box[2][2];
            double fb = (r[1]-fc*box[2][1])/box[1][1];
            double fa = (r[0]-fc*box[2][0]-fb*box[1][0])/box[0][0];
            fractional[i] = Vec3(fa-floor(fa), fb-floor(fb), fc-floor(fc));
        }
    }

    void boundedFractions(const vector<Vec3>& centres, double width, vector<Vec3>& fractional) {
        Vec3 lower = centres.empty() ? Vec3() : centres[0], upper = lower;
        for (const Vec3& r : centres)
            for (int k = 0; k < 3; k++) {
                lower[k] = min(lower[k], r[k]);
                upper[k] = max(upper[k], r[k]);
            }
        Vec3 extent = upper-lower;
        for (int k = 0; k < 3; k++)
            numCells[k] = max(1, min(1000, (int) floor(extent[k]/width)));
        limitCellCount(centres.size());
        for (size_t i = 0; i < centres.size(); i++)
            for (int k = 0; k < 3; k++)
                fractional[i][k] = (extent[k] > 0 ? (centres[i][k]-lower[k])/extent[k] : 0.0);
    }

    /** Keep at most about 8 cells per rod: wider cells stay correct, and a sparse system stays small. */
    void limitCellCount(size_t numRods) {
        double total = (double) numCells[0]*numCells[1]*numCells[2];
        double allowed = 8.0*numRods+27.0;
        if (total <= allowed)
            return;
        double shrink = cbrt(total/allowed);
        for (int k = 0; k < 3; k++)
            numCells[k] = max(1, (int) floor(numCells[k]/shrink));
    }

    void neighbourCells(int cell, vector<int>& neighbours) const {
        int c[3] = {cell%numCells[0], (cell/numCells[0])%numCells[1], cell/(numCells[0]*numCells[1])};
        neighbours.clear();
        for (int dz = -1; dz <= 1; dz++)
            for (int dy = -1; dy <= 1; dy++)
                for (int dx = -1; dx <= 1; dx++) {
                    int n[3] = {c[0]+dx, c[1]+dy, c[2]+dz};
                    bool inside = true;
                    for (int k = 0; k < 3; k++) {
                        if (wraps)
                            n[k] = (n[k]+numCells[k])%numCells[k];
                        else if (n[k] < 0 || n[k] >= numCells[k])
                            inside = false;
                    }
                    int other = index(n[0], n[1], n[2]);
                    if (inside && find(neighbours.begin(), neighbours.end(), other) == neighbours.end())
                        neighbours.push_back(other);
                }
    }

    int numCells[3];
    bool wraps;
    vector<int> cellOf, cellStart, members;
};

} // namespace

SpherocylinderContactFinder::SpherocylinderContactFinder(const SpherocylinderForce& force) :
        skin(0.0), listValid(false), numListBuilds(0) {
    int numRods = force.getNumRods();
    end1.resize(numRods);
    end2.resize(numRods);
    diameter.resize(numRods);
    for (int i = 0; i < numRods; i++)
        force.getRodParameters(i, end1[i], end2[i], diameter[i]);
    periodic = force.usesPeriodicBoundaryConditions();
    updateParameters(force);
    double largest = 0.0;
    for (double d : diameter)
        largest = max(largest, d);
    setSkin(0.3*largest);
}

void SpherocylinderContactFinder::setSkin(double newSkin) {
    if (!(newSkin >= 0.0 && isfinite(newSkin))) {
        stringstream msg;
        msg << "SpherocylinderForce: neighbour-list skin = " << newSkin << " is invalid; it must be zero or positive";
        throw OpenMMException(msg.str());
    }
    skin = newSkin;
    listValid = false;
}

void SpherocylinderContactFinder::updateParameters(const SpherocylinderForce& force) {
    // SpherocylinderForceImpl has checked that the rods' end particles are unchanged.
    for (int i = 0; i < (int) end1.size(); i++) {
        int p1, p2;
        force.getRodParameters(i, p1, p2, diameter[i]);
    }
    springConstant = force.getSpringConstant();
    double s = sin(force.getParallelThreshold());
    sin2Threshold = s*s;
    listValid = false;
}

void SpherocylinderContactFinder::findContacts(const vector<Vec3>& positions, const Vec3* boxVectors, vector<RodPairContact>& contacts) const {
    int numRods = end1.size();
    const Vec3* box = (periodic ? boxVectors : NULL);
    capStart.resize(numRods);
    capEnd.resize(numRods);
    centre.resize(numRods);
    halfLength.resize(numRods);
    double maxLength = 0.0, maxDiameter = 0.0;
    for (int i = 0; i < numRods; i++) {
        for (int p : {end1[i], end2[i]})
            if (!(isfinite(positions[p][0]) && isfinite(positions[p][1]) && isfinite(positions[p][2]))) {
                stringstream msg;
                msg << "SpherocylinderForce: position of particle " << p << " (a cap centre of rod " << i << ") is not finite: ("
                    << positions[p][0] << ", " << positions[p][1] << ", " << positions[p][2] << ")";
                throw OpenMMException(msg.str());
            }
        Vec3 axis = positions[end2[i]]-positions[end1[i]];
        if (box != NULL)
            axis = minimumImage(axis, box);
        capStart[i] = positions[end1[i]];
        capEnd[i] = capStart[i]+axis;
        centre[i] = capStart[i]+axis*0.5;
        halfLength[i] = 0.5*sqrt(axis.dot(axis));
        maxLength = max(maxLength, 2*halfLength[i]);
        maxDiameter = max(maxDiameter, diameter[i]);
    }
    if (box != NULL)
        SpherocylinderForceImpl::checkPeriodicBox(box, maxLength+maxDiameter);
    if (listIsStale(box))
        buildNeighbourList(box, maxLength+maxDiameter);
    contacts.clear();
    for (const pair<int, int>& p : neighbourPairs) {
        Vec3 separation = centre[p.first]-centre[p.second];
        if (box != NULL)
            separation = minimumImage(separation, box);
        evaluatePair(p.first, p.second, (centre[p.first]-separation)-centre[p.second], contacts);
    }
}

bool SpherocylinderContactFinder::listIsStale(const Vec3* box) const {
    int numRods = end1.size();
    if (!listValid || skin == 0.0 || (int) listStart.size() != numRods)
        return true;
    // An isotropic rescaling of the box by lambda (affine compression, as in an enthalpy minimisation) keeps the
    // list: compared with the rescaled configuration, no cap moved more than half of what is left of the skin after
    // the pair distances shrank by at most |1 - lambda| (d_max + skin).
    double scale = 1.0, margin = skin;
    if (box != NULL) {
        scale = box[0][0]/listBox[0][0];
        double mismatch = 0.0;
        for (int k = 0; k < 3; k++) {
            Vec3 d = box[k]-listBox[k]*scale;
            mismatch += sqrt(d.dot(d));
        }
        if (!(mismatch <= 1e-12*sqrt(box[0].dot(box[0]))))
            return true;
        double largest = 0.0;
        for (double d : diameter)
            largest = max(largest, d);
        margin -= fabs(1.0-scale)*(largest+skin)+mismatch;
        if (margin <= 0.0)
            return true;
    }
    double limit = 0.25*margin*margin;
    for (int i = 0; i < numRods; i++) {
        Vec3 d1 = capStart[i]-listStart[i]*scale, d2 = capEnd[i]-listEnd[i]*scale;
        if (d1.dot(d1) > limit || d2.dot(d2) > limit)
            return true;
    }
    return false;
}

void SpherocylinderContactFinder::buildNeighbourList(const Vec3* box, double reach) const {
    neighbourPairs.clear();
    CentreCells cells(centre, box, max(reach+skin, 1e-6));
    auto visit = [&](int i, int j) {
        Vec3 separation = centre[i]-centre[j];
        if (box != NULL)
            separation = minimumImage(separation, box);
        double range = 0.5*(diameter[i]+diameter[j])+skin;
        double sphere = halfLength[i]+halfLength[j]+range;
        if (separation.dot(separation) >= sphere*sphere)
            return;
        Vec3 shift = (centre[i]-separation)-centre[j];
        Backbone<double> bi(toVec3T(capStart[i]), toVec3T(capEnd[i]));
        Backbone<double> bj(toVec3T(capStart[j]+shift), toVec3T(capEnd[j]+shift));
        PairGeometry<double> g(bi, bj, 0.0);
        if (g.r.dot(g.r) < range*range)
            neighbourPairs.push_back(make_pair(i, j));
    };
    cells.forEachPair(visit);
    listStart = capStart;
    listEnd = capEnd;
    if (box != NULL)
        for (int k = 0; k < 3; k++)
            listBox[k] = box[k];
    listValid = true;
    numListBuilds++;
}

void SpherocylinderContactFinder::evaluatePair(int i, int j, const Vec3& shift, vector<RodPairContact>& contacts) const {
    double contactDistance = 0.5*(diameter[i]+diameter[j]);
    Vec3 separation = centre[i]-(centre[j]+shift);
    double reach = halfLength[i]+halfLength[j]+contactDistance;
    if (separation.dot(separation) >= reach*reach)
        return;
    Backbone<double> bi(toVec3T(capStart[i]), toVec3T(capEnd[i]));
    Backbone<double> bj(toVec3T(capStart[j]+shift), toVec3T(capEnd[j]+shift));
    PairGeometry<double> g(bi, bj, sin2Threshold);
    double distance = sqrt(g.r.dot(g.r));
    if (distance >= contactDistance)
        return;
    RodPairContact c;
    c.rodI = i;
    c.rodJ = j;
    c.s = g.s;
    c.t = g.t;
    c.sClosest = g.sClosest;
    c.tClosest = g.tClosest;
    c.overlap = contactDistance-distance;
    c.energy = 0.5*springConstant*c.overlap*c.overlap;
    c.weightI = (bi.halfLength > 0 ? 0.5+0.5*g.s/bi.halfLength : 0.5);
    c.weightJ = (bj.halfLength > 0 ? 0.5+0.5*g.t/bj.halfLength : 0.5);
    Vec3 ui(bi.axis.x, bi.axis.y, bi.axis.z), uj(bj.axis.x, bj.axis.y, bj.axis.z);
    c.normal = (distance > 0 ? Vec3(g.r.x, g.r.y, g.r.z)/distance : crossingNormal(ui, uj));
    c.separation = separation;
    c.endFlagI = endFlag(g.sClosest, bi.halfLength);
    c.endFlagJ = endFlag(g.tClosest, bj.halfLength);
    if (!g.inBand || distance == 0.0) {
        // Outside the band the closest point is optimal, so by the envelope theorem
        // the gradient is k delta r_hat at the contact, shared by the lever rule.
        Vec3 f = c.normal*(springConstant*c.overlap);
        c.endForces[0] = f*(1.0-c.weightI);
        c.endForces[1] = f*c.weightI;
        c.endForces[2] = -f*(1.0-c.weightJ);
        c.endForces[3] = -f*c.weightJ;
    }
    else {
        // Inside the band the contact location depends on the coordinates: differentiate it all.
        Backbone<PairDual> di(dualPoint(capStart[i], 0), dualPoint(capEnd[i], 3));
        Backbone<PairDual> dj(dualPoint(capStart[j]+shift, 6), dualPoint(capEnd[j]+shift, 9));
        PairGeometry<PairDual> dg(di, dj, sin2Threshold);
        PairDual overlap = contactDistance-sqrt(dg.r.dot(dg.r));
        PairDual energy = overlap*overlap*(0.5*springConstant);
        for (int a = 0; a < 4; a++)
            c.endForces[a] = -Vec3(energy.grad[3*a], energy.grad[3*a+1], energy.grad[3*a+2]);
    }
    contacts.push_back(c);
}
