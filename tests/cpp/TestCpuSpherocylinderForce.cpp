/* Runs the shared SpherocylinderForce tests on the CPU platform with 1, 2 and 3 threads. */
#include "SpherocylinderForceTests.h"
#include "openmm/Platform.h"

extern "C" void registerSpherocylinderCpuKernelFactories();

Platform* platform;
map<string, string> platformProperties;
double tolerance = 1e-10;

int main() {
    try {
        Platform::loadPluginsFromDirectory(OPENMM_PLUGIN_DIR);
        registerSpherocylinderCpuKernelFactories();
        platform = findUsablePlatform("CPU", "OpenMM's CPU plugin did not load");
        if (platform == NULL)
            return SKIP_TEST;
        for (string threads : {"1", "2", "3"}) {
            platformProperties["Threads"] = threads;
            runSpherocylinderForceTests();
            cout << "CPU, " << threads << " threads: all tests passed" << endl;
        }
    }
    catch (const exception& e) {
        cout << "exception: " << e.what() << endl;
        return 1;
    }
    cout << "Done" << endl;
    return 0;
}
