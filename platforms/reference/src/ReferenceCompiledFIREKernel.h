#ifndef OPENMM_SC_REFERENCE_COMPILED_FIRE_KERNEL_H_
#define OPENMM_SC_REFERENCE_COMPILED_FIRE_KERNEL_H_

#include "CompiledFIREKernels.h"
#include "internal/CompiledFIREStepRule.h"
#include "openmm/Vec3.h"
#include <functional>
#include <vector>

namespace OpenMMSC {

/**
 * CompiledFIREIntegrator on the Reference platform and on the CPU platform (whose
 * Context data is the Reference platform's): double precision, RATTLE and the
 * cap centres' placement done here. Each step does the arithmetic of
 * FIREIntegrator's CustomIntegrator program, operation by operation and in the
 * same order, over the massive particles only, with one stored per-particle
 * vector (the positions before the drift, then this step's velocity before the
 * forces are projected).
 *
 * RATTLE: when every constraint (of those OpenMM applies: not between two
 * massless particles) is isolated, no particle in two of them, as for rods, each
 * is solved in closed form: the velocity projection exactly (CCMA's first
 * iteration, which for one bond is exact), the position projection by the root
 * of |d + h s|^2 = L^2 continuous with h = 0 (s the reference bond vector, d the
 * unconstrained one), the point to which CCMA's (SHAKE's) iteration converges,
 * so the positions differ from CCMA's by less than the constraint tolerance.
 * Any other constraint topology uses the Context's ReferenceConstraints (CCMA,
 * SETTLE). The sites are placed here when all are TwoParticleAverageSites of
 * real particles, otherwise by the Context's ReferenceVirtualSites.
 *
 * The per-particle work is split into shares: disjoint sets of massive particles,
 * the isolated constraints among them and the sites placed from them, so that a
 * share's passes touch only its own particles. The Reference platform runs one
 * share (all particles in index order); the CPU platform's kernel
 * (CpuIntegrateCompiledFIREStepKernel) runs one share per thread of its pool,
 * with the step's sums added share by share in share order, so the trajectory
 * depends on the number of threads only through the order of those sums.
 */
class ReferenceIntegrateCompiledFIREStepKernel : public IntegrateCompiledFIREStepKernel {
public:
    ReferenceIntegrateCompiledFIREStepKernel(std::string name, const OpenMM::Platform& platform) :
            IntegrateCompiledFIREStepKernel(name, platform), maxShares(1), particlesPerShare(1) {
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
protected:
    /**
     * Split the work into at most maxCount shares of at least minParticles massive particles each; call
     * before initialize(). Only systems whose constraints are all isolated are split; the others keep one share.
     */
    void setSharing(int maxCount, int minParticles) {
        maxShares = maxCount;
        particlesPerShare = minParticles;
    }
    /** The number of shares initialize() made. */
    int getNumShares() const {
        return shares.size();
    }
    /** Run work(share) for every share; here one after the other, on the CPU platform on its threads. */
    virtual void forEachShare(const std::function<void (int)>& work);
private:
    /** A disjoint part of the work: massive particles (in index order), the bonds between them, the sites placed from them. */
    struct Share {
        std::vector<int> particles, bonds, sites;
    };
    void buildShares(int numParticles);
    /** The first passes of a step up to the sums: RATTLE on the drift velocity, v = f/m projected, the three sums. */
    void projectShare(OpenMM::ContextImpl& context, const Share& share, double kick, double tolerance, double sums[3]);
    /** The mixing, the half kick, the drift, RATTLE on the positions, v from the constrained drift, the sites. */
    void driftShare(OpenMM::ContextImpl& context, const Share& share, const CompiledFIREStepRule::Mixing& mixing, double kick,
                    double tolerance);
    /** RATTLE on the positions x (reference positions: the bond directions); closed form or the Context's CCMA. */
    void constrainPositions(OpenMM::ContextImpl& context, const Share& share, std::vector<OpenMM::Vec3>& reference,
                            std::vector<OpenMM::Vec3>& x, double tolerance);
    /** RATTLE on the velocities v at the positions x; closed form or the Context's CCMA. */
    void constrainVelocities(OpenMM::ContextImpl& context, const Share& share, std::vector<OpenMM::Vec3>& x,
                             std::vector<OpenMM::Vec3>& v, double tolerance);
    /** One isolated distance constraint: the particles, L^2, their inverse masses and CCMA's 0.5/(w1 + w2). */
    struct Bond {
        int particle1, particle2;
        double distance2, inverseMass1, inverseMass2, reducedMass;
    };
    /** The constraints when all are isolated (closed form); otherwise empty and closedFormConstraints false. */
    std::vector<Bond> bonds;
    bool closedFormConstraints;
    /** Place the sites of a share (all sites: ReferenceVirtualSites when not all are averages), as OpenMM's CustomIntegrator does. */
    void placeVirtualSites(const Share& share, std::vector<OpenMM::Vec3>& positions) const;
    /** Place the sites no share places: all of them when not all are averages, else those whose particles lie in two shares. */
    void placeRemainingSites(OpenMM::ContextImpl& context, std::vector<OpenMM::Vec3>& positions) const;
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
    /** The shares, the sites placed after them (indices into averageSites), and the most shares allowed. */
    std::vector<Share> shares;
    std::vector<int> remainingSites;
    int maxShares, particlesPerShare;
    std::vector<double> masses, inverseMasses;
    /** x before the drift between steps; within a step, the velocity before the forces are projected. */
    std::vector<OpenMM::Vec3> saved;
    /** The positions before FIRE 2.0's step back (the reference of its RATTLE). */
    std::vector<OpenMM::Vec3> stepBackReference;
    CompiledFIREIntegrator::StepControl control;
};

} // namespace OpenMMSC

#endif
