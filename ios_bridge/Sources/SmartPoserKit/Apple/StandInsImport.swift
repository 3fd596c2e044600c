// On Linux the Apple adapters (Core ML, Core Motion, Nearby Interaction, WatchConnectivity) compile against
// the AppleStandIns target, a dependency on Linux only (Package.swift); re-exported so code that uses the
// adapters' API there (the tests) sees the same names as on Apple platforms.
#if os(Linux)
@_exported import AppleStandIns
#endif
