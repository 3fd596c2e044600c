// Apple platforms only: the exported Core ML streaming models through CoreMLPoseModel, on the same stream
// as the pure-Swift model. Linux counterpart (runs everywhere): GoldenFixtureTests.testReferenceModelStreamsLikeRuntimeRef.
#if canImport(CoreML)
import CoreML
import Foundation
import XCTest

@testable import SmartPoserKit

final class CoreMLModelTests: XCTestCase {
    func run(_ name: String) throws {
        let dir = GoldenFixtureTests.dir
        let model = try CoreMLPoseModel(url: dir.appendingPathComponent(name))
        let s = try StreamFixture.load(dir.appendingPathComponent("stream.json"))
        var rolling = RollingWindow()
        var worst = 0.0
        for (n, (frame, want)) in zip(s.frames, s.outputs).enumerated() {
            _ = try rolling.push(frame, timestamp: Double(n))
            let (joints, _) = try model.predict(window: rolling.current)  // every frame, in order: the model keeps its window
            guard let w = want else { continue }
            worst = max(worst, zip(joints, w.jointsSpan).map { abs($0 - $1) }.max()!)
        }
        // the mixed-precision tolerance of export/config.py (6e-4 arm spans)
        XCTAssertLessThanOrEqual(worst, 6e-4, "\(name) vs runtime_ref: \(worst)")
    }

    func testStatelessStreamingModel() throws { try run("SmartPoserStreamingStateless.mlpackage") }

    func testStatefulStreamingModel() throws {
        guard #available(iOS 18.0, macOS 15.0, *) else { throw XCTSkip("stateful Core ML needs iOS 18 / macOS 15") }
        try run("SmartPoserStreaming.mlpackage")
    }
}
#endif
