#ifndef OPENMM_SC_FORWARD_DUAL_H_
#define OPENMM_SC_FORWARD_DUAL_H_

/**
 * Forward-mode automatic differentiation with a fixed number of independent
 * variables. A ForwardDual<N> carries a value and its gradient with respect to
 * N inputs. The contact geometry is written once as a template; evaluated with
 * double it gives values, evaluated with ForwardDual<12> it gives the exact
 * gradient of the same expression with respect to the 12 cap-centre
 * coordinates of a pair of rods. Branches (clamps, min, max) are taken on the
 * value, so the gradient is that of the branch that is active.
 */

#include <cmath>

namespace OpenMMSC {

using std::sqrt;

template <int N>
struct ForwardDual {
    double value;
    double grad[N];

    ForwardDual() : value(0.0) {
        for (int k = 0; k < N; k++)
            grad[k] = 0.0;
    }
    ForwardDual(double x) : value(x) {
        for (int k = 0; k < N; k++)
            grad[k] = 0.0;
    }
    /** An independent variable: value x, gradient the unit vector e_index. */
    static ForwardDual variable(double x, int index) {
        ForwardDual d(x);
        d.grad[index] = 1.0;
        return d;
    }
    ForwardDual operator-() const {
        ForwardDual r;
        r.value = -value;
        for (int k = 0; k < N; k++)
            r.grad[k] = -grad[k];
        return r;
    }
    ForwardDual& operator+=(const ForwardDual& b) {
        value += b.value;
        for (int k = 0; k < N; k++)
            grad[k] += b.grad[k];
        return *this;
    }
    ForwardDual& operator-=(const ForwardDual& b) {
        value -= b.value;
        for (int k = 0; k < N; k++)
            grad[k] -= b.grad[k];
        return *this;
    }
    ForwardDual& operator*=(const ForwardDual& b) {
        for (int k = 0; k < N; k++)
            grad[k] = grad[k]*b.value + value*b.grad[k];
        value *= b.value;
        return *this;
    }
    ForwardDual& operator/=(const ForwardDual& b) {
        double inv = 1.0/b.value;
        double q = value*inv;
        for (int k = 0; k < N; k++)
            grad[k] = (grad[k] - q*b.grad[k])*inv;
        value = q;
        return *this;
    }
};

template <int N> ForwardDual<N> operator+(ForwardDual<N> a, const ForwardDual<N>& b) { return a += b; }
template <int N> ForwardDual<N> operator-(ForwardDual<N> a, const ForwardDual<N>& b) { return a -= b; }
template <int N> ForwardDual<N> operator*(ForwardDual<N> a, const ForwardDual<N>& b) { return a *= b; }
template <int N> ForwardDual<N> operator/(ForwardDual<N> a, const ForwardDual<N>& b) { return a /= b; }
template <int N> ForwardDual<N> operator+(ForwardDual<N> a, double b) { a.value += b; return a; }
template <int N> ForwardDual<N> operator+(double b, ForwardDual<N> a) { a.value += b; return a; }
template <int N> ForwardDual<N> operator-(ForwardDual<N> a, double b) { a.value -= b; return a; }
template <int N> ForwardDual<N> operator-(double b, const ForwardDual<N>& a) { return (-a) + b; }
template <int N> ForwardDual<N> operator*(ForwardDual<N> a, double b) {
    a.value *= b;
    for (int k = 0; k < N; k++)
        a.grad[k] *= b;
    return a;
}
template <int N> ForwardDual<N> operator*(double b, const ForwardDual<N>& a) { return a*b; }
template <int N> ForwardDual<N> operator/(const ForwardDual<N>& a, double b) { return a*(1.0/b); }
template <int N> bool operator<(const ForwardDual<N>& a, const ForwardDual<N>& b) { return a.value < b.value; }
template <int N> bool operator>(const ForwardDual<N>& a, const ForwardDual<N>& b) { return a.value > b.value; }

/** Square root; the caller guarantees a strictly positive argument. */
template <int N> ForwardDual<N> sqrt(const ForwardDual<N>& a) {
    ForwardDual<N> r;
    r.value = std::sqrt(a.value);
    double scale = 0.5/r.value;
    for (int k = 0; k < N; k++)
        r.grad[k] = a.grad[k]*scale;
    return r;
}

/** The value of a plain or dual number. */
inline double valueOf(double x) { return x; }
template <int N> double valueOf(const ForwardDual<N>& x) { return x.value; }

} // namespace OpenMMSC

#endif
