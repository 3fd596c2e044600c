// swift-tools-version:5.9
// SmartPoserKit: sensor frames -> features -> model -> joints, for iOS apps (added by URL) and tested on Linux.
// No dependencies. The one product is the library; SmartPoserBench is an executable target only (SwiftPM
// still builds it: `swift run SmartPoserBench FIXTURES_DIR`, `python tools/swift_bench.py FIXTURES_DIR`).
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
        .testTarget(
            name: "SmartPoserKitTests",
            dependencies: ["SmartPoserKit", .target(name: "AppleStandIns", condition: .when(platforms: [.linux]))],
            path: "ios_bridge/Tests/SmartPoserKitTests"
        ),
    ]
)
