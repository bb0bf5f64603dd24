/* Runs the shared SpherocylinderForce tests on the Reference platform (the CPU platform has TestCpuSpherocylinderForce). */
#include "SpherocylinderForceTests.h"
#include "openmm/Platform.h"

extern "C" void registerSpherocylinderReferenceKernelFactories();

Platform* platform;
map<string, string> platformProperties;
double tolerance = 1e-10;

int main() {
    try {
        Platform::loadPluginsFromDirectory(OPENMM_PLUGIN_DIR);
        registerSpherocylinderReferenceKernelFactories();
        for (string name : {"Reference"}) {
            try {
                platform = &Platform::getPlatformByName(name);
            }
            catch (const exception& e) {
                cout << name << ": SKIPPED, OpenMM has no such platform here" << endl;
                continue;
            }
            runSpherocylinderForceTests();
            cout << name << ": all tests passed" << endl;
        }
    }
    catch (const exception& e) {
        cout << "exception: " << e.what() << endl;
        return 1;
    }
    cout << "Done" << endl;
    return 0;
}
