// swift-tools-version:5.9
// SmartPoserKit: sensor frames -> features -> model -> joints, for iOS apps (added by URL) and tested on Linux.
// No dependencies. The one product is the library; SmartPoserBench is an executable target only (SwiftPM
// still builds it: `swift run SmartPoserBench FIXTURES_DIR`, `python -m smartposer.ios_bridge.bench`).
import PackageDescription

let package = Package(
    name: "SmartPoserKit",
    platforms: [.iOS(.v16), .macOS(.v13), .watchOS(.v9)],
    products: [
        .library(name: "SmartPoserKit", targets: ["SmartPoserKit"]),
    ],
    targets: [
        .target(
            name: "SmartPoserKit", path: "ios_bridge/Sources/SmartPoserKit",
            // the shipped checkpoint's weights (and, when bundled, its Core ML model):
            // regenerate with `python -m smartposer.ios_bridge.resources`
            resources: [.copy("Resources/DefaultModel")]
        ),
        .executableTarget(name: "SmartPoserBench", dependencies: ["SmartPoserKit"], path: "ios_bridge/Sources/SmartPoserBench"),
        .testTarget(
            name: "SmartPoserKitTests", dependencies: ["SmartPoserKit"], path: "ios_bridge/Tests/SmartPoserKitTests"
        ),
    ]
)
