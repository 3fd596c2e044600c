// swift-tools-version:6.0
// SmartPoserKit: sensor frames -> features -> model -> joints, for iOS apps (added by URL) and tested on Linux.
// No dependencies. Swift 6 language mode for every target: complete strict concurrency checking, so the
// compiler proves the package free of data races. The one product is the library; SmartPoserBench and
// SmartPoserReplay are executable targets only (SwiftPM still builds them: `swift run SmartPoserBench
// FIXTURES_DIR`, `python tools/swift_bench.py FIXTURES_DIR`; `swift run SmartPoserReplay FIXTURE`).
import PackageDescription

let package = Package(
    name: "SmartPoserKit",
    platforms: [.iOS(.v16), .macOS(.v13), .watchOS(.v9)],
    products: [
        .library(name: "SmartPoserKit", targets: ["SmartPoserKit"]),
    ],
    targets: [
        // Signature-level stand-ins of Core ML, Core Motion, Nearby Interaction and WatchConnectivity, so the
        // Apple adapters compile and are tested on Linux. Linked on Linux only: the shipping library on Apple
        // platforms never contains them.
        .target(name: "AppleStandIns", path: "ios_bridge/Sources/AppleStandIns"),
        .target(
            name: "SmartPoserKit",
            dependencies: [.target(name: "AppleStandIns", condition: .when(platforms: [.linux]))],
            path: "ios_bridge/Sources/SmartPoserKit",
            // the shipped checkpoint's weights (and, when bundled, its Core ML model):
            // regenerate with `python tools/ios_resources.py`
            resources: [.copy("Resources/DefaultModel")]
        ),
        .executableTarget(name: "SmartPoserBench", dependencies: ["SmartPoserKit"], path: "ios_bridge/Sources/SmartPoserBench"),
        // replays a conformance fixture or session events through the async tracker and prints the poses
        .executableTarget(name: "SmartPoserReplay", dependencies: ["SmartPoserKit"], path: "ios_bridge/Sources/SmartPoserReplay"),
        .testTarget(
            name: "SmartPoserKitTests",
            dependencies: ["SmartPoserKit", .target(name: "AppleStandIns", condition: .when(platforms: [.linux]))],
            path: "ios_bridge/Tests/SmartPoserKitTests"
        ),
    ],
    swiftLanguageModes: [.v6]
)
