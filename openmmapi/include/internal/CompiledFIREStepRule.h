#ifndef OPENMM_SC_COMPILED_FIRE_STEP_RULE_H_
#define OPENMM_SC_COMPILED_FIRE_STEP_RULE_H_

#include "CompiledFIREIntegrator.h"
#include <algorithm>
#include <cmath>

namespace OpenMMSC {

/**
 * The scalar half of a CompiledFIREIntegrator step, shared by every platform's kernel: the uphill
 * guard, the mixing coefficients and the step control, each expression written as FIREIntegrator's
 * CustomIntegrator program states it (openmm_sc/fire.py), with Lepton's left-to-right evaluation,
 * so that the kernels give the same trajectory to rounding. The kernels do the per-particle passes.
 */
namespace CompiledFIREStepRule {

/** Lepton's step(x): 1 for x >= 0, else 0. */
inline double stepFunction(double x) {
    return (x >= 0.0 ? 1.0 : 0.0);
}

/** A reset: dt <- max(dt*f_dec, dt_min), a <- alpha_start, n_positive <- 0, one more reset. The caller zeroes v if asked. */
inline void reset(CompiledFIREIntegrator::StepControl& control, const CompiledFIREIntegrator& integrator) {
    control.stepSize = std::max(control.stepSize*integrator.getStepDecrease(), integrator.getMinStepSize());
    control.alpha = integrator.getAlphaStart();
    control.numPositive = 0;
    control.numResets++;
}

/**
 * The start of a step: the uphill guard. Sets control.uphill (and resets if so) and clears control.drifted.
 *
 * @param energy      the potential energy at the current positions (kJ/mol)
 * @param[out] kick   the pending half kick's factor 0.5*dt_drift (ps), 0 when no drift is pending
 * @return whether the last drift is undone: the caller restores x <- x_before, zeroes v and ends the step
 */
inline bool beginStep(CompiledFIREIntegrator::StepControl& control, const CompiledFIREIntegrator& integrator, double energy, double& kick) {
    // uphill = drifted*step(uphill_tolerance)*step(energy - energy_before - uphill_tolerance*abs(energy_before) - 1e-300)
    const double tolerance = integrator.getUphillTolerance();
    const double drifted = (control.drifted ? 1.0 : 0.0);
    const double uphill = drifted*stepFunction(tolerance)
            *stepFunction(energy - control.energyBefore - tolerance*std::fabs(control.energyBefore) - 1e-300);
    kick = 0.5*control.driftStepSize*drifted;   // kick = 0.5*dt_drift*drifted
    control.drifted = false;
    control.uphill = (uphill > 0);
    if (control.uphill)
        reset(control, integrator);
    return control.uphill;
}

/** What the per-particle passes do after the sums. */
struct Mixing {
    /** v <- keep*(saved + kick*v) + steer*m*v + halfStep*f/m before the drift. */
    double keep, steer;
    /** FIRE 2.0 on P < 0: x <- x - stepBack*(saved + kick*v), RATTLE, v <- 0, no drift. */
    bool stepBack;
    double stepBackSize;
    /** Whether to drift, with this step (ps). */
    bool drift;
    double stepSize;
};

/**
 * The mixing and the step control from the step's three sums.
 *
 * @param power   P = sum m v.(saved + kick v) over the DOFs, v the projected acceleration
 * @param vNorm   |saved + kick v|
 * @param fNorm   |m v|, the projected force's norm
 */
inline Mixing control(CompiledFIREIntegrator::StepControl& control, const CompiledFIREIntegrator& integrator,
                      double power, double vNorm, double fNorm, double energy) {
    Mixing mixing;
    const double a = control.alpha;
    mixing.keep = 1 - a*(1 - stepFunction(-power)) - (1 - stepFunction(power));
    mixing.steer = a*vNorm/std::max(fNorm, 1e-300)*(1 - stepFunction(-power));
    if (power > 0) {
        control.numPositive++;
        if (control.numPositive > integrator.getMinPositiveSteps()) {
            control.stepSize = std::min(control.stepSize*integrator.getStepIncrease(), integrator.getMaxStepSize());
            control.alpha = control.alpha*integrator.getAlphaDecay();
        }
    }
    mixing.stepBack = false;
    mixing.stepBackSize = 0.0;
    mixing.drift = true;
    if (integrator.getVariant() == CompiledFIREIntegrator::FIRE2) {
        if (power < 0) {
            mixing.stepBack = true;
            mixing.stepBackSize = 0.5*control.stepSize;
            reset(control, integrator);
        }
        mixing.drift = (power >= 0);   // P = NaN neither steps back nor drifts, as in the program
    }
    else if (power < 0)
        reset(control, integrator);
    mixing.stepSize = control.stepSize;
    if (mixing.drift) {
        control.energyBefore = energy;
        control.driftStepSize = control.stepSize;
        control.drifted = true;
    }
    return mixing;
}

} // namespace CompiledFIREStepRule

} // namespace OpenMMSC

#endif
