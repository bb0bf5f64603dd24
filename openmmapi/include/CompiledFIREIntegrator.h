#ifndef OPENMM_SC_COMPILED_FIRE_INTEGRATOR_H_
#define OPENMM_SC_COMPILED_FIRE_INTEGRATOR_H_

#include "openmm/Integrator.h"
#include "openmm/Kernel.h"
#include "internal/windowsExportSpherocylinder.h"
#include <string>
#include <vector>

namespace OpenMMSC {

class IntegrateCompiledFIREStepKernel;

/**
 * FIRE energy minimisation for constrained rigid rods, compiled: the same step
 * rule as the Python CustomIntegrator openmm_sc.FIREIntegrator (velocity
 * Verlet + RATTLE + FIRE mixing and step control + an uphill guard, with the
 * FIRE 2.0 variant), executed by a platform kernel with one force-and-energy
 * evaluation per step and no per-step interpretation of a program.
 *
 * One step finishes the previous velocity-Verlet step and starts the next:
 *
 * 1. uphill guard: if a drift is pending and the potential energy rose over
 *    it by more than uphillTolerance |E_before|, the drift is undone
 *    (x <- x_before), v <- 0, FIRE resets (dt <- max(dt fDec, dtMin),
 *    a <- alphaStart, n_positive <- 0) and the step ends there;
 * 2. the second half kick v += dt_old f/(2m), RATTLE on the velocities, and
 *    P = F.v with F the force projected on the constraint manifold;
 * 3. mixing v <- (1-a) v + a |v| F/|F| for P > 0; after more than nMin steps
 *    with P > 0, dt <- min(dt fInc, dtMax) and a <- a fAlpha; for P < 0, a
 *    reset (FIRE: v <- 0 through the mixing; FIRE 2.0: x <- x - dt v/2, RATTLE,
 *    v <- 0, and no drift this step); P = 0 keeps v;
 * 4. the first half kick v += dt f/(2m), the drift x += dt v, RATTLE on the
 *    positions, v <- (x - x_before)/dt.
 *
 * The trajectory equals FIREIntegrator's to rounding and the constraint
 * tolerance (tests/test_compiled_fire.py), not bit for bit: on Reference and
 * CPU, when every constraint is an isolated two-particle distance constraint
 * (no particle in two, as for rods), the kernel solves each RATTLE projection
 * in closed form (the velocity exactly, the positions by the root of
 * |d + h s|^2 = L^2 continuous with 0), where FIREIntegrator's CCMA iterates
 * to the tolerance (1e-12, relative to the bond length); with any other
 * constraint topology the kernel uses the Context's CCMA and the two agree
 * bit for bit (tests/test_compiled_fire_constraints.py).
 * Massless particles (virtual sites) are placed by OpenMM after each step and
 * are otherwise left alone. Times are in ps, energies in kJ/mol.
 */
class OPENMM_EXPORT_SC CompiledFIREIntegrator : public OpenMM::Integrator {
public:
    /** The step rule on P < 0: plain FIRE, or FIRE 2.0's half step back (Guenole et al. 2020). */
    enum Variant {
        FIRE = 0,
        FIRE2 = 1
    };
    /**
     * Create a CompiledFIREIntegrator. Every value is checked; an invalid one throws an
     * OpenMMException naming the class, the parameter and the value.
     *
     * @param dtStart          the initial step (ps), > 0
     * @param dtMax            the largest step (ps), >= dtStart
     * @param dtMin            the smallest step after resets (ps), 0 < dtMin <= dtStart
     * @param nMin             steps with P > 0 before the step may grow, >= 0
     * @param fInc             step growth factor, >= 1
     * @param fDec             step reduction factor on a reset, 0 < fDec < 1
     * @param alphaStart       initial mixing parameter, 0 <= alphaStart <= 1
     * @param fAlpha           mixing decay factor, 0 < fAlpha <= 1
     * @param uphillTolerance  a drift that raises the energy by more than this fraction of |E| is
     *                         undone; a negative value disables the guard (dimensionless)
     * @param variant          FIRE or FIRE2
     */
    explicit CompiledFIREIntegrator(double dtStart = 0.005, double dtMax = 0.05, double dtMin = 1e-5, int nMin = 5,
                                    double fInc = 1.1, double fDec = 0.5, double alphaStart = 0.1, double fAlpha = 0.99,
                                    double uphillTolerance = 1e-12, Variant variant = FIRE);
    /** The initial step (ps). */
    double getStartStepSize() const {
        return dtStart;
    }
    /** The largest step (ps). */
    double getMaxStepSize() const {
        return dtMax;
    }
    /** The smallest step (ps). */
    double getMinStepSize() const {
        return dtMin;
    }
    /** Steps with P > 0 before the step may grow. */
    int getMinPositiveSteps() const {
        return nMin;
    }
    /** The step growth factor. */
    double getStepIncrease() const {
        return fInc;
    }
    /** The step reduction factor on a reset. */
    double getStepDecrease() const {
        return fDec;
    }
    /** The initial mixing parameter. */
    double getAlphaStart() const {
        return alphaStart;
    }
    /** The mixing decay factor. */
    double getAlphaDecay() const {
        return fAlpha;
    }
    /** The uphill tolerance (fraction of |E|; negative: no guard). */
    double getUphillTolerance() const {
        return uphillTolerance;
    }
    /** The variant, FIRE or FIRE2. */
    Variant getVariant() const {
        return variant;
    }
    /** The current FIRE step dt (ps); it changes as the integrator runs. */
    double getStepSize() const;
    /** Set the current FIRE step dt (ps), > 0. */
    void setStepSize(double size);
    /** The current mixing parameter a. */
    double getAlpha() const;
    /** Consecutive steps with P > 0 since the last reset. */
    int getNumPositiveSteps() const;
    /** Resets so far: steps with P < 0 and undone uphill drifts (P = 0 is no reset). */
    int getNumResets() const;
    /** Whether the last step undid an uphill drift. */
    bool getLastStepUphill() const;
    /**
     * Reset the step size to dtStart, the mixing to alphaStart, the count of positive steps to 0,
     * and forget the pending half kick. The velocities and the reset count are left as they are.
     */
    void restart();
    /**
     * Advance by a number of FIRE steps; each evaluates the forces and the energy once.
     *
     * @param steps  the number of steps
     */
    void step(int steps);
    /**
     * The step-control state shared with the platform kernel. The kernel owns the live copy while
     * the integrator is bound to a Context.
     */
    struct StepControl {
        /** The current step (ps). */
        double stepSize;
        /** The mixing parameter a. */
        double alpha;
        /** Consecutive steps with P > 0. */
        int numPositive;
        /** Resets so far. */
        int numResets;
        /** Whether the last step undid an uphill drift. */
        bool uphill;
        /** Whether the last step drifted (its second half kick and uphill check are pending). */
        bool drifted;
        /** The potential energy before the pending drift (kJ/mol). */
        double energyBefore;
        /** The step of the pending drift (ps). */
        double driftStepSize;
    };
    /** The step-control state (from the kernel when bound to a Context). */
    StepControl getStepControl() const;
    /** Replace the step-control state (in the kernel when bound to a Context). */
    void setStepControl(const StepControl& control);
protected:
    void initialize(OpenMM::ContextImpl& context);
    void cleanup();
    std::vector<std::string> getKernelNames();
    double computeKineticEnergy();
    bool kineticEnergyRequiresForce() const {
        return false;
    }
private:
    double dtStart, dtMax, dtMin, fInc, fDec, alphaStart, fAlpha, uphillTolerance;
    int nMin;
    Variant variant;
    StepControl control;
    OpenMM::Kernel kernel;
    /** The implementation behind kernel while bound to a Context, else NULL. */
    IntegrateCompiledFIREStepKernel* stepKernel = NULL;
};

} // namespace OpenMMSC

#endif
