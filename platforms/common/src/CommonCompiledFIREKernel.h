#ifndef OPENMM_SC_COMMON_COMPILED_FIRE_KERNEL_H_
#define OPENMM_SC_COMMON_COMPILED_FIRE_KERNEL_H_

#include "CompiledFIREKernels.h"
#include "openmm/common/ComputeArray.h"
#include "openmm/common/ComputeContext.h"
#include "openmm/common/ComputeKernel.h"

namespace OpenMMSC {

/**
 * CompiledFIREIntegrator on OpenMM's common compute framework (OpenCL, CUDA): the per-particle passes in
 * device kernels (kernels/compiledFire.cc), RATTLE and the virtual sites through OpenMM's
 * IntegrationUtilities, the three sums (P = F.v, |v|^2, |F|^2) reduced on the device and downloaded
 * (three numbers a step); the scalar step rule (CompiledFIREStepRule) runs on the host, as the uphill
 * guard needs the energy that OpenMM's force evaluation downloads anyway. The atoms are never
 * reordered by this integrator (the saved positions would have to follow them).
 */
class CommonIntegrateCompiledFIREStepKernel : public IntegrateCompiledFIREStepKernel {
public:
    CommonIntegrateCompiledFIREStepKernel(std::string name, const OpenMM::Platform& platform, OpenMM::ComputeContext& cc) :
            IntegrateCompiledFIREStepKernel(name, platform), cc(cc) {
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
    /** Set a real-valued argument in the precision of the kernels' mixed type. */
    void setMixedArg(OpenMM::ComputeKernel& kernel, int index, double value);
    OpenMM::ComputeContext& cc;
    OpenMM::ComputeKernel restoreKernel, accelerateKernel, sumsKernel, stepBackKernel, mixKernel, moveKernel;
    /** x before the last drift between steps; within a step the velocity before the forces are projected. */
    OpenMM::ComputeArray saved;
    OpenMM::ComputeArray sums;
    int groupSize;
    bool mixedIsDouble;
    CompiledFIREIntegrator::StepControl control;
};

} // namespace OpenMMSC

#endif
