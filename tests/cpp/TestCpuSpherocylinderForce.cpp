/*
 * Runs the shared SpherocylinderForce tests on the CPU platform with 1, 2 and 3 threads, then compares the CPU
 * kernel with the Reference kernel (energies, forces and virials within 1e-12 relative) on scenes with
 * near-parallel pairs in and just outside the band, crossing rods and rods across the periodic faces, and
 * checks that the Threads property is honoured.
 */
#include "SpherocylinderForceTests.h"
#include "openmm/Platform.h"

extern "C" void registerSpherocylinderReferenceKernelFactories();
extern "C" void registerSpherocylinderCpuKernelFactories();

Platform* platform;
map<string, string> platformProperties;
double tolerance = 1e-10;

namespace {

/** Energy, forces and virial of one evaluation. */
struct Result {
    double energy;
    vector<Vec3> forces;
    vector<double> virial;
    string threads;
};

/** A scene of overlapping rods: random ones, near-parallel pairs, crossings, and rods at the box faces. */
RodScene makeScene(int seed, bool periodic, double threshold, double damping) {
    mt19937 random(seed);
    uniform_real_distribution<double> uniform(0.0, 1.0);
    normal_distribution<double> gauss(0.0, 1.0);
    RodScene scene;
    scene.force->setParallelThreshold(threshold);
    scene.force->setDampingCoefficient(damping);
    Vec3 a(18, 0, 0), b(3, 19, 0), c(-2.5, 4, 20);
    if (periodic)
        scene.setBox(a, b, c);
    auto point = [&]() {
        return a*uniform(random)+b*uniform(random)+c*uniform(random);
    };
    auto direction = [&]() {
        Vec3 u(gauss(random), gauss(random), gauss(random));
        return u/sqrt(u.dot(u));
    };
    for (int i = 0; i < 300; i++)
        scene.add(point(), direction(), 0.5+4.5*uniform(random), (i%2 == 0 ? 1.0 : 1.4));
    // Side-by-side pairs at angles from 1e-9 rad to 3 times the threshold (in the band, at its edge, beyond it).
    for (int i = 0; i < 60; i++) {
        Vec3 centre = point(), u = direction(), side = u.cross(direction());
        side = side/sqrt(side.dot(side));
        double angle = (i%3 == 0 ? 1e-9*pow(10.0, i%7) : 3.0*max(threshold, 0.02)*uniform(random));
        Vec3 tilted = u*cos(angle)+side.cross(u)*sin(angle);
        scene.add(centre, u, 4.0, 1.0);
        scene.add(centre+side*(0.9+0.2*uniform(random))+u*(2*uniform(random)-1), tilted, 4.0, 1.0);
    }
    // Crossing rods: exactly through each other, and at small distances.
    for (int i = 0; i < 20; i++) {
        Vec3 centre = point(), u = direction(), v = u.cross(direction());
        v = v/sqrt(v.dot(v));
        scene.add(centre, u, 3.0, 1.0);
        scene.add(centre+u.cross(v)*(i%2 == 0 ? 0.0 : 0.3*uniform(random)), v, 3.0, 1.4);
    }
    // Centres within half a diameter of a face, so that pairs meet through it.
    for (int i = 0; i < 40; i++) {
        double f[3] = {uniform(random), uniform(random), uniform(random)};
        f[i%3] = (i%2 == 0 ? 0.01 : 0.99);
        scene.add(a*f[0]+b*f[1]+c*f[2], direction(), 0.5+4.5*uniform(random), 1.0);
    }
    return scene;
}

Result evaluateOn(RodScene& scene, Platform& on, const map<string, string>& properties, const vector<Vec3>& positions,
                  const vector<Vec3>& velocities) {
    VerletIntegrator integrator(0.001);
    Context context(scene.system, integrator, on, properties);
    context.setPositions(positions);
    context.setVelocities(velocities);
    State state = context.getState(State::Energy | State::Forces);
    Result result;
    result.energy = state.getPotentialEnergy();
    result.forces = state.getForces();
    result.virial = scene.force->getVirial(context);
    result.threads = (on.getName() == "CPU" ? on.getPropertyValue(context, "Threads") : "");
    return result;
}

void assertAgree(const Result& expected, const Result& found, double relative, const string& what) {
    double largest = 0.0, virialScale = 0.0;
    for (const Vec3& f : expected.forces)
        largest = max(largest, sqrt(f.dot(f)));
    for (double w : expected.virial)
        virialScale = max(virialScale, fabs(w));
    ASSERT(largest > 0.0 && expected.energy > 0.0);
    stringstream msg;
    if (!(fabs(found.energy-expected.energy) <= relative*expected.energy))
        msg << what << ": energy " << found.energy << " against " << expected.energy << endl;
    for (size_t p = 0; p < expected.forces.size(); p++) {
        Vec3 d = found.forces[p]-expected.forces[p];
        if (!(sqrt(d.dot(d)) <= relative*largest)) {
            msg << what << ": force on particle " << p << " differs by " << sqrt(d.dot(d)) << " (largest force " << largest << ")" << endl;
            break;
        }
    }
    for (int k = 0; k < 9; k++)
        if (!(fabs(found.virial[k]-expected.virial[k]) <= relative*virialScale))
            msg << what << ": virial component " << k << " " << found.virial[k] << " against " << expected.virial[k] << endl;
    if (!msg.str().empty())
        throw OpenMMException(msg.str());
}

/** CPU (1, 2 and 3 threads) against Reference within 1e-12, at the start and after moves within and beyond the skin. */
void testCpuAgreesWithReference(bool periodic, double threshold, double damping) {
    Platform& reference = Platform::getPlatformByName("Reference");
    RodScene scene = makeScene(periodic ? 11 : 12, periodic, threshold, damping);
    mt19937 random(13);
    normal_distribution<double> gauss(0.0, 1.0);
    vector<Vec3> positions = scene.positions, velocities(positions.size());
    for (Vec3& v : velocities)
        v = Vec3(gauss(random), gauss(random), gauss(random));
    for (double step : {0.0, 0.01, 0.5}) {
        for (Vec3& x : positions)
            x += Vec3(gauss(random), gauss(random), gauss(random))*step;
        Result expected = evaluateOn(scene, reference, map<string, string>(), positions, velocities);
        for (string threads : {"1", "2", "3"}) {
            map<string, string> properties = {{"Threads", threads}};
            Result found = evaluateOn(scene, *platform, properties, positions, velocities);
            ASSERT_EQUAL(threads, found.threads);
            stringstream what;
            what << "CPU (" << threads << " threads) against Reference, periodic " << periodic << ", threshold " << threshold
                 << ", damping " << damping << ", step " << step;
            assertAgree(expected, found, 1e-12, what.str());
        }
    }
}

/** The Threads property reaches the kernel: 1 and 2 threads give the same result, and the Context reports 2. */
void testThreadsProperty() {
    RodScene scene = makeScene(14, true, 0.01, 0.0);
    vector<Vec3> velocities(scene.positions.size());
    Result one = evaluateOn(scene, *platform, {{"Threads", "1"}}, scene.positions, velocities);
    Result two = evaluateOn(scene, *platform, {{"Threads", "2"}}, scene.positions, velocities);
    ASSERT_EQUAL(string("1"), one.threads);
    ASSERT_EQUAL(string("2"), two.threads);
    assertAgree(one, two, 1e-12, "CPU, 2 threads against 1 thread");
}

} // namespace

int main() {
    try {
        Platform::loadPluginsFromDirectory(OPENMM_PLUGIN_DIR);
        registerSpherocylinderReferenceKernelFactories();
        registerSpherocylinderCpuKernelFactories();
        platform = findUsablePlatform("CPU", "OpenMM's CPU plugin did not load");
        if (platform == NULL)
            return SKIP_TEST;
        for (string threads : {"1", "2", "3"}) {
            platformProperties["Threads"] = threads;
            runSpherocylinderForceTests();
            cout << "CPU, " << threads << " threads: all tests passed" << endl;
        }
        for (bool periodic : {true, false})
            for (double threshold : {0.01, 0.05, 0.0})
                testCpuAgreesWithReference(periodic, threshold, 0.0);
        testCpuAgreesWithReference(true, 0.01, 0.3);
        testThreadsProperty();
        cout << "CPU against Reference: all agreement tests passed" << endl;
    }
    catch (const exception& e) {
        cout << "exception: " << e.what() << endl;
        return 1;
    }
    cout << "Done" << endl;
    return 0;
}
