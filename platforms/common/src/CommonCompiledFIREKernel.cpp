#include "CommonCompiledFIREKernel.h"
#include "CommonSpherocylinderKernelSources.h"
#include "internal/CompiledFIREStepRule.h"
#include "openmm/OpenMMException.h"
#include "openmm/common/ContextSelector.h"
#include "openmm/common/IntegrationUtilities.h"
#include "openmm/internal/ContextImpl.h"
#include <cmath>
#include <map>
#include <vector>

using namespace OpenMMSC;
using namespace OpenMM;
using std::map;
using std::string;
using std::vector;

void CommonIntegrateCompiledFIREStepKernel::initialize(const System& system, const CompiledFIREIntegrator& integrator) {
    cc.initializeContexts();
    ContextSelector selector(cc);
    mixedIsDouble = (cc.getUseDoublePrecision() || cc.getUseMixedPrecision());
    groupSize = 1;
    while (2*groupSize <= std::min(256, cc.getMaxThreadBlockSize()))
        groupSize *= 2;
    map<string, string> defines;
    defines["NUM_ATOMS"] = cc.intToString(cc.getNumAtoms());
    defines["PADDED_NUM_ATOMS"] = cc.intToString(cc.getPaddedNumAtoms());
    defines["FIRE_GROUP_SIZE"] = cc.intToString(groupSize);
    ComputeProgram program = cc.compileProgram(CommonSpherocylinderKernelSources::compiledFire, defines);
    restoreKernel = program->createKernel("fireRestore");
    accelerateKernel = program->createKernel("fireAccelerate");
    sumsKernel = program->createKernel("fireSums");
    stepBackKernel = program->createKernel("fireStepBack");
    mixKernel = program->createKernel("fireMixAndKick");
    moveKernel = program->createKernel("fireMove");
    if (mixedIsDouble) {
        saved.initialize<mm_double4>(cc, cc.getPaddedNumAtoms(), "fireSaved");
        saved.upload(vector<mm_double4>(cc.getPaddedNumAtoms(), mm_double4(0, 0, 0, 0)));
        sums.initialize<double>(cc, 3, "fireSums");
    }
    else {
        saved.initialize<mm_float4>(cc, cc.getPaddedNumAtoms(), "fireSaved");
        saved.upload(vector<mm_float4>(cc.getPaddedNumAtoms(), mm_float4(0, 0, 0, 0)));
        sums.initialize<float>(cc, 3, "fireSums");
    }
    IntegrationUtilities& integration = cc.getIntegrationUtilities();
    ArrayInterface& correction = (cc.getUseMixedPrecision() ? cc.getPosqCorrection() : cc.getPosq());
    restoreKernel->addArg(cc.getPosq());
    restoreKernel->addArg(correction);
    restoreKernel->addArg(cc.getVelm());
    restoreKernel->addArg(saved);
    accelerateKernel->addArg(cc.getVelm());
    accelerateKernel->addArg(saved);
    accelerateKernel->addArg(cc.getLongForceBuffer());
    sumsKernel->addArg(cc.getVelm());
    sumsKernel->addArg(saved);
    sumsKernel->addArg(sums);
    sumsKernel->addArg();                            // kick
    stepBackKernel->addArg(cc.getVelm());
    stepBackKernel->addArg(saved);
    stepBackKernel->addArg(integration.getPosDelta());
    stepBackKernel->addArg();                        // kick
    stepBackKernel->addArg();                        // step back
    mixKernel->addArg(cc.getPosq());
    mixKernel->addArg(correction);
    mixKernel->addArg(cc.getVelm());
    mixKernel->addArg(saved);
    mixKernel->addArg(integration.getPosDelta());
    mixKernel->addArg(cc.getLongForceBuffer());
    for (int i = 0; i < 5; i++)
        mixKernel->addArg();                         // kick, keep, steer, halfStep, dt
    moveKernel->addArg(cc.getPosq());
    moveKernel->addArg(correction);
    moveKernel->addArg(cc.getVelm());
    moveKernel->addArg(integration.getPosDelta());
    moveKernel->addArg();                            // drift
    moveKernel->addArg();                            // dt
    control = integrator.getStepControl();
}

void CommonIntegrateCompiledFIREStepKernel::setMixedArg(ComputeKernel& kernel, int index, double value) {
    if (mixedIsDouble)
        kernel->setArg<double>(index, value);
    else
        kernel->setArg<float>(index, (float) value);
}

void CommonIntegrateCompiledFIREStepKernel::execute(ContextImpl& context, const CompiledFIREIntegrator& integrator, double energy) {
    ContextSelector selector(cc);
    IntegrationUtilities& integration = cc.getIntegrationUtilities();
    const int numAtoms = cc.getNumAtoms();
    const double tolerance = integrator.getConstraintTolerance();
    double kick;
    if (CompiledFIREStepRule::beginStep(control, integrator, energy, kick))
        restoreKernel->execute(numAtoms);
    else {
        if (kick > 0)
            integration.applyVelocityConstraints(tolerance);
        accelerateKernel->execute(numAtoms);
        integration.applyVelocityConstraints(tolerance);
        setMixedArg(sumsKernel, 3, kick);
        sumsKernel->execute(groupSize, groupSize);
        double power, vNorm2, fNorm2;
        if (mixedIsDouble) {
            vector<double> values;
            sums.download(values);
            power = values[0], vNorm2 = values[1], fNorm2 = values[2];
        }
        else {
            vector<float> values;
            sums.download(values);
            power = values[0], vNorm2 = values[1], fNorm2 = values[2];
        }
        CompiledFIREStepRule::Mixing mixing = CompiledFIREStepRule::control(control, integrator, power, std::sqrt(vNorm2),
                                                                            std::sqrt(fNorm2), energy);
        if (mixing.stepBack) {
            setMixedArg(stepBackKernel, 3, kick);
            setMixedArg(stepBackKernel, 4, mixing.stepBackSize);
            stepBackKernel->execute(numAtoms);
            integration.applyConstraints(tolerance);
            moveKernel->setArg<int>(4, 0);
            setMixedArg(moveKernel, 5, mixing.stepSize);
            moveKernel->execute(numAtoms);
        }
        if (mixing.drift) {
            setMixedArg(mixKernel, 6, kick);
            setMixedArg(mixKernel, 7, mixing.keep);
            setMixedArg(mixKernel, 8, mixing.steer);
            setMixedArg(mixKernel, 9, 0.5*mixing.stepSize);
            setMixedArg(mixKernel, 10, mixing.stepSize);
            mixKernel->execute(numAtoms);
            integration.applyConstraints(tolerance);
            moveKernel->setArg<int>(4, 1);
            setMixedArg(moveKernel, 5, mixing.stepSize);
            moveKernel->execute(numAtoms);
        }
    }
    integration.computeVirtualSites();
    cc.setTime(cc.getTime()+control.stepSize);
    cc.setStepCount(cc.getStepCount()+1);
}

double CommonIntegrateCompiledFIREStepKernel::computeKineticEnergy(ContextImpl& context, const CompiledFIREIntegrator& integrator) {
    ContextSelector selector(cc);
    return cc.getIntegrationUtilities().computeKineticEnergy(0.0);
}
