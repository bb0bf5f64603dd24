#include "CompiledFIREIntegrator.h"
#include "CompiledFIREKernels.h"
#include "openmm/Context.h"
#include "openmm/OpenMMException.h"
#include "openmm/internal/ContextImpl.h"
#include <cmath>
#include <sstream>

using namespace OpenMMSC;
using namespace OpenMM;
using std::string;
using std::vector;

static void check(bool ok, const string& parameter, double value, const string& rule) {
    if (!ok) {
        std::stringstream message;
        message.precision(17);
        message << "CompiledFIREIntegrator: " << parameter << " = " << value << " is invalid (" << rule << ")";
        throw OpenMMException(message.str());
    }
}

CompiledFIREIntegrator::CompiledFIREIntegrator(double dtStart, double dtMax, double dtMin, int nMin, double fInc, double fDec,
                                               double alphaStart, double fAlpha, double uphillTolerance, Variant variant) :
        dtStart(dtStart), dtMax(dtMax), dtMin(dtMin), fInc(fInc), fDec(fDec), alphaStart(alphaStart), fAlpha(fAlpha),
        uphillTolerance(uphillTolerance), nMin(nMin), variant(variant) {
    // The rules of openmm_sc.fire._check_parameters, written so that NaN fails them too.
    check(dtStart > 0 && std::isfinite(dtStart), "dt_start", dtStart, "it must be > 0");
    check(dtMax >= dtStart && std::isfinite(dtMax), "dt_max", dtMax, "it must be >= dt_start");
    check(dtMin > 0 && dtMin <= dtStart, "dt_min", dtMin, "it must be > 0 and <= dt_start");
    check(nMin >= 0, "n_min", nMin, "it must be >= 0");
    check(fInc >= 1 && std::isfinite(fInc), "f_inc", fInc, "it must be >= 1");
    check(fDec > 0 && fDec < 1, "f_dec", fDec, "it must be > 0 and < 1");
    check(alphaStart >= 0 && alphaStart <= 1, "alpha_start", alphaStart, "it must be in [0, 1]");
    check(fAlpha > 0 && fAlpha <= 1, "f_alpha", fAlpha, "it must be > 0 and <= 1");
    check(!std::isnan(uphillTolerance), "uphill_tolerance", uphillTolerance, "it must be a number");
    check(variant == FIRE || variant == FIRE2, "variant", variant, "use FIRE (0) or FIRE2 (1)");
    Integrator::setStepSize(dtStart);
    setConstraintTolerance(1e-12);
    control.stepSize = dtStart;
    control.alpha = alphaStart;
    control.numPositive = 0;
    control.numResets = 0;
    control.uphill = false;
    control.drifted = false;
    control.energyBefore = 0.0;
    control.driftStepSize = 0.0;
}

void CompiledFIREIntegrator::initialize(ContextImpl& contextRef) {
    if (owner != NULL && &contextRef.getOwner() != owner)
        throw OpenMMException("CompiledFIREIntegrator: this integrator is already bound to a context");
    context = &contextRef;
    owner = &contextRef.getOwner();
    kernel = context->getPlatform().createKernel(IntegrateCompiledFIREStepKernel::Name(), contextRef);
    IntegrateCompiledFIREStepKernel& newKernel = kernel.getAs<IntegrateCompiledFIREStepKernel>();
    newKernel.initialize(contextRef.getSystem(), *this);
    stepKernel = &newKernel;
}

void CompiledFIREIntegrator::cleanup() {
    if (stepKernel != NULL)
        control = stepKernel->getStepControl();
    stepKernel = NULL;
    kernel = Kernel();
}

vector<string> CompiledFIREIntegrator::getKernelNames() {
    return {IntegrateCompiledFIREStepKernel::Name()};
}

double CompiledFIREIntegrator::computeKineticEnergy() {
    return stepKernel->computeKineticEnergy(*context, *this);
}

CompiledFIREIntegrator::StepControl CompiledFIREIntegrator::getStepControl() const {
    if (stepKernel != NULL)
        return stepKernel->getStepControl();
    return control;
}

void CompiledFIREIntegrator::setStepControl(const StepControl& newControl) {
    check(newControl.stepSize > 0 && std::isfinite(newControl.stepSize), "step size", newControl.stepSize, "it must be > 0");
    control = newControl;
    Integrator::setStepSize(newControl.stepSize);
    if (stepKernel != NULL)
        stepKernel->setStepControl(newControl);
}

double CompiledFIREIntegrator::getStepSize() const {
    return getStepControl().stepSize;
}

void CompiledFIREIntegrator::setStepSize(double size) {
    StepControl newControl = getStepControl();
    newControl.stepSize = size;
    setStepControl(newControl);
}

double CompiledFIREIntegrator::getAlpha() const {
    return getStepControl().alpha;
}

int CompiledFIREIntegrator::getNumPositiveSteps() const {
    return getStepControl().numPositive;
}

int CompiledFIREIntegrator::getNumResets() const {
    return getStepControl().numResets;
}

bool CompiledFIREIntegrator::getLastStepUphill() const {
    return getStepControl().uphill;
}

void CompiledFIREIntegrator::restart() {
    StepControl newControl = getStepControl();
    newControl.stepSize = dtStart;
    newControl.alpha = alphaStart;
    newControl.numPositive = 0;
    newControl.drifted = false;
    setStepControl(newControl);
}

void CompiledFIREIntegrator::step(int steps) {
    if (context == NULL)
        throw OpenMMException("CompiledFIREIntegrator: this integrator is not bound to a context");
    for (int i = 0; i < steps; ++i) {
        context->updateContextState();
        double energy = context->calcForcesAndEnergy(true, true, getIntegrationForceGroups());
        stepKernel->execute(*context, *this, energy);
    }
}
