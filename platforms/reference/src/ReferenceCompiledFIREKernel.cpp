#include "ReferenceCompiledFIREKernel.h"
#include "internal/CompiledFIREStepRule.h"
#include "openmm/OpenMMException.h"
#include "openmm/VirtualSite.h"
#include "openmm/internal/ContextImpl.h"
#include "openmm/reference/ReferenceConstraints.h"
#include "openmm/reference/ReferencePlatform.h"
#include "openmm/reference/ReferenceVirtualSites.h"
#include <algorithm>
#include <cmath>

using namespace OpenMMSC;
using namespace OpenMM;
using std::vector;

// Each expression below is written as FIREIntegrator's CustomIntegrator program states it (openmm_sc/fire.py),
// with Lepton's left-to-right evaluation, so that the two give the same trajectory to rounding; the comments
// quote the program. The scalar part (uphill guard, mixing coefficients, step control) is CompiledFIREStepRule.

static ReferencePlatform::PlatformData& platformData(ContextImpl& context) {
    return *reinterpret_cast<ReferencePlatform::PlatformData*>(context.getPlatformData());
}

void ReferenceIntegrateCompiledFIREStepKernel::initialize(const System& system, const CompiledFIREIntegrator& integrator) {
    int numParticles = system.getNumParticles();
    masses.resize(numParticles);
    inverseMasses.resize(numParticles);
    massive.clear();
    for (int i = 0; i < numParticles; i++) {
        masses[i] = system.getParticleMass(i);
        inverseMasses[i] = (masses[i] == 0.0 ? 0.0 : 1.0/masses[i]);
        if (masses[i] != 0.0)
            massive.push_back(i);
    }
    saved.assign(numParticles, Vec3());
    control = integrator.getStepControl();
    averageSites.clear();
    allSitesAreAverages = true;
    for (int i = 0; i < numParticles && allSitesAreAverages; i++) {
        if (!system.isVirtualSite(i))
            continue;
        const TwoParticleAverageSite* site = dynamic_cast<const TwoParticleAverageSite*>(&system.getVirtualSite(i));
        if (site == NULL || system.isVirtualSite(site->getParticle(0)) || system.isVirtualSite(site->getParticle(1)))
            allSitesAreAverages = false;
        else
            averageSites.push_back({i, site->getParticle(0), site->getParticle(1), site->getWeight(0), site->getWeight(1)});
    }
    if (!allSitesAreAverages)
        averageSites.clear();
    // The constraints ReferenceConstraints applies (it skips those between two massless particles, the only
    // ones OpenMM allows with a massless particle); closed form if no particle is in two of them.
    bonds.clear();
    closedFormConstraints = true;
    vector<int> constraintCount(numParticles, 0);
    for (int i = 0; i < system.getNumConstraints(); i++) {
        int particle1, particle2;
        double distance;
        system.getConstraintParameters(i, particle1, particle2, distance);
        if (masses[particle1] == 0.0 && masses[particle2] == 0.0)
            continue;
        constraintCount[particle1]++;
        constraintCount[particle2]++;
        if (constraintCount[particle1] > 1 || constraintCount[particle2] > 1)
            closedFormConstraints = false;
        const double w1 = inverseMasses[particle1], w2 = inverseMasses[particle2];
        bonds.push_back({particle1, particle2, distance*distance, w1, w2, 0.5/(w1 + w2)});
    }
    if (!closedFormConstraints)
        bonds.clear();
    buildShares(numParticles);
}

void ReferenceIntegrateCompiledFIREStepKernel::buildShares(int numParticles) {
    // A bond's particles go to one share, with the bond; so does a massive particle in no bond. Units (a bond, or a
    // lone particle) are dealt to the shares in the order of their first particle, about equal numbers of particles
    // each, so each share is a contiguous stretch of the particles when bonds join neighbours (as for rods).
    int numShares = (closedFormConstraints ? std::max(1, std::min(maxShares, (int) massive.size()/particlesPerShare)) : 1);
    vector<int> bondOf(numParticles, -1);
    for (int b = 0; b < (int) bonds.size(); b++) {
        bondOf[bonds[b].particle1] = b;
        bondOf[bonds[b].particle2] = b;
    }
    vector<int> shareOf(numParticles, -1);
    shares.assign(numShares, Share());
    int dealt = 0, numMassive = massive.size();
    for (int i : massive) {
        if (shareOf[i] >= 0)
            continue;
        int share = (int) ((long long) dealt*numShares/std::max(1, numMassive));
        int b = bondOf[i];
        if (b < 0) {
            shareOf[i] = share;
            dealt++;
            continue;
        }
        shares[share].bonds.push_back(b);
        for (int j : {bonds[b].particle1, bonds[b].particle2})
            if (masses[j] != 0.0 && shareOf[j] < 0) {
                shareOf[j] = share;
                dealt++;
            }
    }
    for (int i : massive)
        shares[shareOf[i]].particles.push_back(i);
    remainingSites.clear();
    for (int s = 0; s < (int) averageSites.size(); s++) {
        const AverageSite& site = averageSites[s];
        // A site of massless particles only moves with them: any share may place it, the first does.
        int share1 = (masses[site.particle1] != 0.0 ? shareOf[site.particle1] : -1);
        int share2 = (masses[site.particle2] != 0.0 ? shareOf[site.particle2] : -1);
        int share = (share1 < 0 ? (share2 < 0 ? 0 : share2) : share1);
        if ((share1 < 0 || share1 == share) && (share2 < 0 || share2 == share))
            shares[share].sites.push_back(s);
        else
            remainingSites.push_back(s);
    }
}

void ReferenceIntegrateCompiledFIREStepKernel::forEachShare(const std::function<void (int)>& work) {
    for (int s = 0; s < (int) shares.size(); s++)
        work(s);
}

void ReferenceIntegrateCompiledFIREStepKernel::constrainVelocities(ContextImpl& context, const Share& share, vector<Vec3>& x,
                                                                   vector<Vec3>& v, double tolerance) {
    if (!closedFormConstraints) {
        platformData(context).constraints->applyToVelocities(x, v, inverseMasses, tolerance);
        return;
    }
    // v_12 <- v_12 - (v_12.r) r/|r|^2 for each bond, shared by the inverse masses: CCMA's first iteration with
    // its arithmetic, after which CCMA's residual is rounding (it may take a second, rounding-sized pass).
    for (int index : share.bonds) {
        const Bond& bond = bonds[index];
        const Vec3 r = x[bond.particle1] - x[bond.particle2];
        const Vec3 relative = v[bond.particle1] - v[bond.particle2];
        const double delta = -2*bond.reducedMass*relative.dot(r)/r.dot(r);
        const Vec3 dr = r*delta;
        v[bond.particle1] += dr*bond.inverseMass1;
        v[bond.particle2] -= dr*bond.inverseMass2;
    }
}

void ReferenceIntegrateCompiledFIREStepKernel::constrainPositions(ContextImpl& context, const Share& share, vector<Vec3>& reference,
                                                                  vector<Vec3>& x, double tolerance) {
    if (!closedFormConstraints) {
        platformData(context).constraints->apply(reference, x, inverseMasses, tolerance);
        return;
    }
    // x_1 += w_1 g s, x_2 -= w_2 g s with s the reference bond vector, so that d = x_1 - x_2 becomes d + h s,
    // h = (w_1 + w_2) g, and |d + h s|^2 = L^2: s.s h^2 + 2 (d.s) h + (d.d - L^2) = 0, whose root continuous
    // with h = 0 is h = -c/(b + sign(b) sqrt(b^2 - s.s c)), b = d.s, c = d.d - L^2. SHAKE's (CCMA's) Newton
    // iteration h <- h - f(h)/f'(h) from h = 0 converges to this root; CCMA stops within its tolerance of it.
    for (int index : share.bonds) {
        const Bond& bond = bonds[index];
        const int i = bond.particle1, j = bond.particle2;
        const Vec3 s = reference[i] - reference[j];
        const Vec3 d = x[i] - x[j];
        const double ss = s.dot(s), b = d.dot(s), c = d.dot(d) - bond.distance2;
        const double discriminant = b*b - ss*c;
        if (discriminant >= 0 && b != 0) {
            const double h = -c/(b + std::copysign(std::sqrt(discriminant), b));
            const Vec3 dr = s*(2*bond.reducedMass*h);
            x[i] += dr*bond.inverseMass1;
            x[j] -= dr*bond.inverseMass2;
            continue;
        }
        // No root along s (a drift far off the bond length) or s perpendicular to d: CCMA's own iteration for
        // this bond, with its tolerance and its 150 iterations, as ReferenceCCMAAlgorithm would do.
        const double lower = 1 - 2*tolerance + tolerance*tolerance, upper = 1 + 2*tolerance + tolerance*tolerance;
        for (int iteration = 0; iteration < 150; iteration++) {
            const Vec3 rp = x[i] - x[j];
            const double rp2 = rp.dot(rp);
            if (rp2 >= lower*bond.distance2 && rp2 <= upper*bond.distance2)
                break;
            const Vec3 dr = s*(bond.reducedMass*(bond.distance2 - rp2)/rp.dot(s));
            x[i] += dr*bond.inverseMass1;
            x[j] -= dr*bond.inverseMass2;
        }
    }
}

void ReferenceIntegrateCompiledFIREStepKernel::placeVirtualSites(const Share& share, vector<Vec3>& x) const {
    for (int s : share.sites) {
        const AverageSite& site = averageSites[s];
        x[site.site] = x[site.particle1]*site.weight1 + x[site.particle2]*site.weight2;
    }
}

void ReferenceIntegrateCompiledFIREStepKernel::placeRemainingSites(ContextImpl& context, vector<Vec3>& x) const {
    if (!allSitesAreAverages) {
        ReferencePlatform::PlatformData& data = platformData(context);
        data.virtualSites->computePositions(context.getSystem(), x, data.periodicBoxVectors);
        return;
    }
    for (int s : remainingSites) {
        const AverageSite& site = averageSites[s];
        x[site.site] = x[site.particle1]*site.weight1 + x[site.particle2]*site.weight2;
    }
}

void ReferenceIntegrateCompiledFIREStepKernel::projectShare(ContextImpl& context, const Share& share, double kick, double tolerance,
                                                            double sums[3]) {
    ReferencePlatform::PlatformData& data = platformData(context);
    vector<Vec3>& x = *data.positions;
    vector<Vec3>& v = *data.velocities;
    const vector<Vec3>& f = *data.forces;
    // RATTLE on the drift velocity, then the force projected on the constraint manifold.
    if (kick > 0)
        constrainVelocities(context, share, x, v, tolerance);
    for (int i : share.particles) {
        saved[i] = v[i];
        for (int j = 0; j < 3; j++)
            v[i][j] = f[i][j]/masses[i];                                                 // v = f/m
    }
    constrainVelocities(context, share, x, v, tolerance);
    // The sums over the DOFs of (saved + kick*v), the half-kicked velocity, and m*v, the projected force.
    double power = 0.0, vNorm = 0.0, fNorm = 0.0;
    for (int i : share.particles) {
        const double m = masses[i];
        double p[3], vv[3], ff[3];
        for (int j = 0; j < 3; j++) {
            const double kicked = saved[i][j] + kick*v[i][j];
            const double projected = m*v[i][j];
            p[j] = projected*kicked;                                                       // m*v*(saved + kick*v)
            vv[j] = kicked*kicked;                                                         // (saved + kick*v)^2
            ff[j] = projected*projected;                                                   // (m*v)^2
        }
        power += p[0]+p[1]+p[2];
        vNorm += vv[0]+vv[1]+vv[2];
        fNorm += ff[0]+ff[1]+ff[2];
    }
    sums[0] = power;
    sums[1] = vNorm;
    sums[2] = fNorm;
}

void ReferenceIntegrateCompiledFIREStepKernel::driftShare(ContextImpl& context, const Share& share, const CompiledFIREStepRule::Mixing& mixing,
                                                          double kick, double tolerance) {
    ReferencePlatform::PlatformData& data = platformData(context);
    vector<Vec3>& x = *data.positions;
    vector<Vec3>& v = *data.velocities;
    const vector<Vec3>& f = *data.forces;
    // Mixing (or the reset's v = 0) and the first half kick:
    // v = keep*(saved + kick*v) + steer*m*v + 0.5*dt*f/m; then the drift, RATTLE, v = (x - saved)/dt.
    const double dt = mixing.stepSize;
    const double halfStep = 0.5*dt;
    const double keep = mixing.keep, steer = mixing.steer;
    for (int i : share.particles) {
        const double m = masses[i];
        const double steerMass = steer*m;
        for (int j = 0; j < 3; j++) {
            const double kicked = keep*(saved[i][j] + kick*v[i][j]) + steerMass*v[i][j] + halfStep*f[i][j]/m;
            v[i][j] = kicked;
            saved[i][j] = x[i][j];
            x[i][j] = x[i][j] + dt*kicked;
        }
    }
    constrainPositions(context, share, saved, x, tolerance);
    for (int i : share.particles)
        for (int j = 0; j < 3; j++)
            v[i][j] = (x[i][j] - saved[i][j])/dt;
    placeVirtualSites(share, x);
}

void ReferenceIntegrateCompiledFIREStepKernel::execute(ContextImpl& context, const CompiledFIREIntegrator& integrator, double energy) {
    ReferencePlatform::PlatformData& data = platformData(context);
    vector<Vec3>& x = *data.positions;
    vector<Vec3>& v = *data.velocities;
    const double tolerance = integrator.getConstraintTolerance();
    double kick;
    if (CompiledFIREStepRule::beginStep(control, integrator, energy, kick)) {
        // Undo the drift (x <- saved) and reset with v <- 0; nothing else this step.
        for (int i : massive) {
            x[i] = saved[i];
            v[i] = Vec3();
        }
        for (const Share& share : shares)
            placeVirtualSites(share, x);
    }
    else {
        // The shares' sums, added in share order.
        int numShares = shares.size();
        vector<double> shareSums(3*numShares);
        forEachShare([&](int s) {
            projectShare(context, shares[s], kick, tolerance, &shareSums[3*s]);
        });
        double power = 0.0, vNorm = 0.0, fNorm = 0.0;
        for (int s = 0; s < numShares; s++) {
            power += shareSums[3*s];
            vNorm += shareSums[3*s+1];
            fNorm += shareSums[3*s+2];
        }
        CompiledFIREStepRule::Mixing mixing = CompiledFIREStepRule::control(control, integrator, power, std::sqrt(vNorm),
                                                                            std::sqrt(fNorm), energy);
        if (mixing.stepBack) {
            // x = x - 0.5*dt*(saved + kick*v), RATTLE on the positions, v <- 0.
            stepBackReference = x;
            for (int i : massive) {
                for (int j = 0; j < 3; j++)
                    x[i][j] = x[i][j] - mixing.stepBackSize*(saved[i][j] + kick*v[i][j]);
                v[i] = Vec3();
            }
            for (const Share& share : shares) {
                constrainPositions(context, share, stepBackReference, x, tolerance);
                placeVirtualSites(share, x);
            }
        }
        if (mixing.drift)
            forEachShare([&](int s) {
                driftShare(context, shares[s], mixing, kick, tolerance);
            });
        else if (!mixing.stepBack)
            for (const Share& share : shares)
                placeVirtualSites(share, x);
    }
    placeRemainingSites(context, x);
    data.time += control.stepSize;
    data.stepCount++;
}

double ReferenceIntegrateCompiledFIREStepKernel::computeKineticEnergy(ContextImpl& context, const CompiledFIREIntegrator& integrator) {
    const vector<Vec3>& v = *platformData(context).velocities;
    double sum = 0.0;
    for (int i : massive) {
        const double m = masses[i];
        sum += m*v[i][0]*v[i][0]/2 + m*v[i][1]*v[i][1]/2 + m*v[i][2]*v[i][2]/2;
    }
    return sum;
}
