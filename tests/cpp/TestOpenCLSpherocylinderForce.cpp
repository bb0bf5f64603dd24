/*
 * Runs the shared SpherocylinderForce tests on OpenMM's OpenCL platform in
 * single, mixed and double precision. When OpenMM has no OpenCL platform or
 * no usable OpenCL device it prints the reason and exits 77, which CTest
 * reports as skipped (SKIP_RETURN_CODE), not passed.
 */
#include "SpherocylinderForceTests.h"
#include "openmm/Platform.h"

extern "C" void registerSpherocylinderOpenCLKernelFactories();

Platform* platform;
map<string, string> platformProperties;
double tolerance;

int main(int argc, char* argv[]) {
    try {
        Platform::loadPluginsFromDirectory(argc > 1 ? argv[1] : OPENMM_PLUGIN_DIR);
        registerSpherocylinderOpenCLKernelFactories();
        platform = findUsablePlatform("OpenCL", "no OpenCL driver");
        if (platform == NULL)
            return SKIP_TEST;  // CTest: skipped (SKIP_RETURN_CODE)
        const char* precisions[] = {"double", "mixed", "single"};
        // Forces accumulate in OpenMM's fixed-point buffer (resolution 2^-32 = 2.3e-10 kJ/mol/nm), so the
        // exact small forces of these tests (0.1) are met to about 1e-9 relative even in double precision.
        double tolerances[] = {1e-8, 1e-6, 1e-4};
        for (int k = 0; k < 3; k++) {
            platformProperties.clear();
            platformProperties["Precision"] = precisions[k];
            tolerance = tolerances[k];
            runSpherocylinderForceTests();
            cout << "OpenCL " << precisions[k] << ": all tests passed" << endl;
        }
    }
    catch (const exception& e) {
        cout << "exception: " << e.what() << endl;
        return 1;
    }
    cout << "Done" << endl;
    return 0;
}
