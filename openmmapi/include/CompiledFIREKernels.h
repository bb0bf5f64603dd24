#ifndef OPENMM_SC_COMPILED_FIRE_KERNELS_H_
#define OPENMM_SC_COMPILED_FIRE_KERNELS_H_

#include "CompiledFIREIntegrator.h"
#include "openmm/KernelImpl.h"
#include "openmm/Platform.h"
#include "openmm/System.h"
#include <string>

namespace OpenMMSC {

/**
 * The kernel interface of CompiledFIREIntegrator, layered like OpenMM's
 * IntegrateVerletStepKernel: the integrator evaluates the forces and the energy
 * once per step and the kernel takes the step. The kernel owns the live
 * step-control state (so that a device kernel may keep it on the device).
 */
class IntegrateCompiledFIREStepKernel : public OpenMM::KernelImpl {
public:
    static std::string Name() {
        return "IntegrateCompiledFIREStep";
    }
    IntegrateCompiledFIREStepKernel(std::string name, const OpenMM::Platform& platform) : OpenMM::KernelImpl(name, platform) {
    }
    /**
     * Initialize the kernel.
     *
     * @param system      the System this kernel will be applied to
     * @param integrator  the CompiledFIREIntegrator this kernel will be used for (its parameters and
     *                    initial step-control state)
     */
    virtual void initialize(const OpenMM::System& system, const CompiledFIREIntegrator& integrator) = 0;
    /**
     * Take one FIRE step. The forces are those of the current positions.
     *
     * @param context     the context in which to execute this kernel
     * @param integrator  the CompiledFIREIntegrator this kernel is being used for
     * @param energy      the potential energy at the current positions (kJ/mol)
     */
    virtual void execute(OpenMM::ContextImpl& context, const CompiledFIREIntegrator& integrator, double energy) = 0;
    /**
     * The kinetic energy sum m v^2 / 2 over the massive particles (kJ/mol).
     *
     * @param context     the context in which to execute this kernel
     * @param integrator  the CompiledFIREIntegrator this kernel is being used for
     */
    virtual double computeKineticEnergy(OpenMM::ContextImpl& context, const CompiledFIREIntegrator& integrator) = 0;
    /** The live step-control state. */
    virtual CompiledFIREIntegrator::StepControl getStepControl() const = 0;
    /** Replace the live step-control state. */
    virtual void setStepControl(const CompiledFIREIntegrator::StepControl& control) = 0;
};

} // namespace OpenMMSC

#endif
