#ifndef OPENMM_SC_REFERENCE_COMPILED_FIRE_KERNEL_H_
#define OPENMM_SC_REFERENCE_COMPILED_FIRE_KERNEL_H_

#include "CompiledFIREKernels.h"
#include "openmm/Vec3.h"
#include <vector>

namespace OpenMMSC {

/**
 * CompiledFIREIntegrator on the Reference platform and on the CPU platform (whose
 * Context data is the Reference platform's): double precision, the Context's
 * ReferenceConstraints for RATTLE and its ReferenceVirtualSites for the cap
 * centres. Each step does the arithmetic of FIREIntegrator's CustomIntegrator
 * program, operation by operation and in the same order, over the massive
 * particles only, with one stored per-particle vector (the positions before the
 * drift, then this step's velocity before the forces are projected).
 */
class ReferenceIntegrateCompiledFIREStepKernel : public IntegrateCompiledFIREStepKernel {
public:
    ReferenceIntegrateCompiledFIREStepKernel(std::string name, const OpenMM::Platform& platform) :
            IntegrateCompiledFIREStepKernel(name, platform) {
    }
    void initialize(const OpenMM::System& system, const CompiledFIREIntegrator& integrator);
    void execute(OpenMM::ContextImpl& context, const CompiledFIREIntegrator& integrator, double energy);
    double computeKineticEnergy(OpenMM::ContextImpl& context, const CompiledFIREIntegrator& integrator);
    CompiledFIREIntegrator::StepControl getStepControl() const {
        return control;
    }
    void setStepControl(const CompiledFIREIntegrator::StepControl& newControl) {
        control = newControl;
    }
private:
    /** Place the virtual sites at the end of a step, as OpenMM's CustomIntegrator does. */
    void placeVirtualSites(OpenMM::ContextImpl& context, std::vector<OpenMM::Vec3>& positions) const;
    /** A TwoParticleAverageSite of two particles that are not sites themselves: x = x1 w1 + x2 w2. */
    struct AverageSite {
        int site, particle1, particle2;
        double weight1, weight2;
    };
    /** The sites when all are such averages (placed here with ReferenceVirtualSites' arithmetic, without its
        per-site type tests); otherwise empty, and ReferenceVirtualSites places them. */
    std::vector<AverageSite> averageSites;
    bool allSitesAreAverages;
    /** The particles with a mass, in index order. */
    std::vector<int> massive;
    std::vector<double> masses, inverseMasses;
    /** x before the drift between steps; within a step, the velocity before the forces are projected. */
    std::vector<OpenMM::Vec3> saved;
    /** The positions before FIRE 2.0's step back (the reference of its RATTLE). */
    std::vector<OpenMM::Vec3> stepBackReference;
    CompiledFIREIntegrator::StepControl control;
};

} // namespace OpenMMSC

#endif
