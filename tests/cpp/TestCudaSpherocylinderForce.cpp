/*
 * Runs the shared SpherocylinderForce tests on OpenMM's CUDA platform in
 * single, mixed and double precision. Without OpenMM's CUDA platform (the
 * openmm-cuda-13 wheel), a CUDA driver or a device it prints the reason and
 * exits 77 (CTest: skipped). The plugin is loaded at run time, so that this program starts on
 * machines without libcuda.
 */
#include "SpherocylinderForceTests.h"
#include "openmm/Platform.h"

Platform* platform;
map<string, string> platformProperties;
double tolerance;

int main(int argc, char* argv[]) {
    try {
        Platform::loadPluginsFromDirectory(OPENMM_PLUGIN_DIR);
        platform = findUsablePlatform("CUDA", "no openmm-cuda-13, or no CUDA driver");
        if (platform == NULL)
            return SKIP_TEST;  // CTest: skipped (SKIP_RETURN_CODE)
        Platform::loadPluginLibrary(argc > 1 ? argv[1] : SPHEROCYLINDER_CUDA_PLUGIN);
        const char* precisions[] = {"double", "mixed", "single"};
        // As on OpenCL: forces accumulate in OpenMM's fixed-point buffer (2^-32 kJ/mol/nm).
        double tolerances[] = {1e-8, 1e-6, 1e-4};
        for (int k = 0; k < 3; k++) {
            platformProperties.clear();
            platformProperties["Precision"] = precisions[k];
            tolerance = tolerances[k];
            runSpherocylinderForceTests();
            cout << "CUDA " << precisions[k] << ": all tests passed" << endl;
        }
    }
    catch (const exception& e) {
        cout << "exception: " << e.what() << endl;
        return 1;
    }
    cout << "Done" << endl;
    return 0;
}
