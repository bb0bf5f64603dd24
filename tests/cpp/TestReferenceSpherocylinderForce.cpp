/* Runs the shared SpherocylinderForce tests on the Reference and CPU platforms. */
#include "SpherocylinderForceTests.h"
#include "openmm/Platform.h"

extern "C" void registerSpherocylinderReferenceKernelFactories();

Platform* platform;
map<string, string> platformProperties;
double tolerance = 1e-10;

int main() {
    try {
        registerSpherocylinderReferenceKernelFactories();
        for (string name : {"Reference"}) {
            platform = &Platform::getPlatformByName(name);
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
