#ifndef OPENMM_SC_SPHEROCYLINDER_GEOMETRY_H_
#define OPENMM_SC_SPHEROCYLINDER_GEOMETRY_H_

/**
 * The one place in openmm-sc where the closest approach of two rod backbones
 * is computed (the GPU kernel source mirrors it line by line). It is a
 * template over the number type: double for values, ForwardDual<12> for the
 * exact gradient inside the near-parallel band.
 *
 * Notation (docs/model.md, "Contact law"; the paper's Eqs. (2), (3)): rod i has cap centres p_i and q_i,
 * centre R_i = (p_i + q_i)/2, half length h_i = |q_i - p_i|/2 and unit axis
 * u_i = (q_i - p_i)/(2 h_i). With D = R_i - R_j the distance vector is
 * r(s, t) = D + s u_i - t u_j for s in [-h_i, h_i], t in [-h_j, h_j].
 */

#include "internal/ForwardDual.h"
#include <cmath>

namespace OpenMMSC {

/** A three-vector over a plain or dual number type. */
template <class T>
struct Vec3T {
    T x, y, z;
    Vec3T() : x(0.0), y(0.0), z(0.0) {}
    Vec3T(T x, T y, T z) : x(x), y(y), z(z) {}
    Vec3T operator+(const Vec3T& b) const { return Vec3T(x+b.x, y+b.y, z+b.z); }
    Vec3T operator-(const Vec3T& b) const { return Vec3T(x-b.x, y-b.y, z-b.z); }
    Vec3T operator*(const T& a) const { return Vec3T(x*a, y*a, z*a); }
    T dot(const Vec3T& b) const { return x*b.x + y*b.y + z*b.z; }
    Vec3T cross(const Vec3T& b) const { return Vec3T(y*b.z-z*b.y, z*b.x-x*b.z, x*b.y-y*b.x); }
};

template <class T> T clampValue(const T& v, const T& lo, const T& hi) {
    if (v < lo)
        return lo;
    if (hi < v)
        return hi;
    return v;
}
template <class T> T maxValue(const T& a, const T& b) { return (a < b ? b : a); }
template <class T> T minValue(const T& a, const T& b) { return (b < a ? b : a); }
template <class T> T absValue(const T& a) { return (valueOf(a) < 0.0 ? T(-a) : a); }

/** Rods shorter than this (in units of the length scale) are treated as spheres. */
const double SPHERE_LENGTH = 1e-12;
/** Below this value of sin^2(theta) the backbones are treated as exactly parallel. */
const double PARALLEL_SIN2 = 1e-14;

/** The backbone of one rod, derived from its two cap centres. */
template <class T>
struct Backbone {
    Vec3T<T> centre, axis;
    T halfLength;
    Backbone(const Vec3T<T>& end1, const Vec3T<T>& end2) {
        Vec3T<T> e = end2-end1;
        T length2 = e.dot(e);
        centre = end1 + e*T(0.5);
        if (valueOf(length2) > SPHERE_LENGTH*SPHERE_LENGTH) {
            T length = sqrt(length2);
            halfLength = length*0.5;
            axis = e*(T(1.0)/length);
        }
        else {
            halfLength = T(0.0);
            axis = Vec3T<T>(T(1.0), T(0.0), T(0.0));
        }
    }
};

/**
 * The closest approach of two backbones (Ericson's segment algorithm) and, in
 * the near-parallel band, the interpolated contact location.
 */
template <class T>
struct PairGeometry {
    T sClosest, tClosest;   // true closest point: backbone parameters of i and j (length)
    T s, t;                 // contact location used for the energy (interpolated in the band)
    Vec3T<T> r;             // r(s, t): points from rod j to rod i (length)
    T bandWeight;           // lambda: 1 outside the band, 0 for exactly parallel rods
    bool inBand;

    /**
     * @param bi, bj          the two backbones, already in the same periodic image
     * @param sin2Threshold   sin^2 of the parallel threshold angle (0 disables the band)
     */
    PairGeometry(const Backbone<T>& bi, const Backbone<T>& bj, double sin2Threshold) {
        Vec3T<T> D = bi.centre - bj.centre;
        T b = bi.axis.dot(bj.axis);
        T c = bi.axis.dot(D);
        T e = bj.axis.dot(D);
        T hi = bi.halfLength, hj = bj.halfLength;
        // |u_i x u_j|^2 keeps its digits for nearly parallel axes, where 1 - b^2 cancels.
        Vec3T<T> normal = bi.axis.cross(bj.axis);
        T sin2 = normal.dot(normal);
        closestPoint(b, c, e, hi, hj, sin2);
        s = sClosest;
        t = tClosest;
        bandWeight = T(1.0);
        // sin2 can round to a tiny negative number for parallel axes, so a zero threshold
        // (band disabled) must be tested explicitly rather than through sin2 < 0.
        inBand = (sin2Threshold > 0.0 && valueOf(hi) > 0.0 && valueOf(hj) > 0.0 && valueOf(sin2) < sin2Threshold);
        if (inBand) {
            // lambda = smoothstep(sin^2 theta / sin^2 theta_thres): C1 at the band's edge and at theta = 0.
            T x = sin2*(1.0/sin2Threshold);
            bandWeight = x*x*(T(3.0) - x*2.0);
            T absB = absValue(b);
            T sCentre = overlapCentre(T(-c), hj*absB, hi);
            T tCentre = overlapCentre(e, hi*absB, hj);
            s = bandWeight*sClosest + (T(1.0)-bandWeight)*sCentre;
            t = bandWeight*tClosest + (T(1.0)-bandWeight)*tCentre;
        }
        r = D + bi.axis*s - bj.axis*t;
    }

private:
    void closestPoint(const T& b, const T& c, const T& e, const T& hi, const T& hj, const T& sin2) {
        if (!(valueOf(hi) > 0.0)) {
            sClosest = T(0.0);
            tClosest = clampValue(e, T(-hj), hj);
            return;
        }
        if (!(valueOf(hj) > 0.0)) {
            tClosest = T(0.0);
            sClosest = clampValue(T(-c), T(-hi), hi);
            return;
        }
        // Stationarity: s = t b - c and t = s b + e.
        if (valueOf(sin2) > PARALLEL_SIN2)
            sClosest = clampValue((b*e - c)/sin2, T(-hi), hi);
        else
            sClosest = T(0.0);
        tClosest = sClosest*b + e;
        if (tClosest < T(-hj) || hj < tClosest) {
            tClosest = clampValue(tClosest, T(-hj), hj);
            sClosest = clampValue(tClosest*b - c, T(-hi), hi);
        }
    }

    /**
     * Centre of the overlap of [-h, h] with the projection [centre-extent, centre+extent]
     * of the other backbone, clamped to [-h, h] when the projections do not overlap.
     */
    static T overlapCentre(const T& centre, const T& extent, const T& h) {
        T lower = maxValue(T(-h), T(centre-extent));
        T upper = minValue(h, T(centre+extent));
        return clampValue(T((lower+upper)*0.5), T(-h), h);
    }
};

} // namespace OpenMMSC

#endif
