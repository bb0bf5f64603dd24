#ifndef OPENMM_SC_WINDOWS_EXPORT_H_
#define OPENMM_SC_WINDOWS_EXPORT_H_

/*
 * Symbol visibility for the openmm-sc plugin library. On Linux and macOS the
 * default visibility is used; on Windows the macro selects dllexport/dllimport.
 */
#if defined(_MSC_VER)
    #if defined(OPENMM_SC_BUILDING_SHARED_LIBRARY)
        #define OPENMM_EXPORT_SC __declspec(dllexport)
    #else
        #define OPENMM_EXPORT_SC __declspec(dllimport)
    #endif
#else
    #define OPENMM_EXPORT_SC __attribute__((visibility("default")))
#endif

#endif
