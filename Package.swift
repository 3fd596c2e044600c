// swift-tools-version:5.9
// SmartPoserKit: sensor frames -> features -> model -> joints, for iOS apps (added by URL) and tested on Linux.
import PackageDescription

let package = Package(
    name: "SmartPoserKit",
    platforms: [.iOS(.v16), .macOS(.v13), .watchOS(.v9)],
    products: [
        .library(name: "SmartPoserKit", targets: ["SmartPoserKit"]),
        .executable(name: "smartposer-swift-bench", targets: ["SmartPoserBench"]),
    ],
    targets: [
        .target(name: "SmartPoserKit", path: "ios_bridge/Sources/SmartPoserKit"),
        .executableTarget(name: "SmartPoserBench", dependencies: ["SmartPoserKit"], path: "ios_bridge/Sources/SmartPoserBench"),
        .testTarget(
            name: "SmartPoserKitTests", dependencies: ["SmartPoserKit"], path: "ios_bridge/Tests/SmartPoserKitTests"
        ),
    ]
)
