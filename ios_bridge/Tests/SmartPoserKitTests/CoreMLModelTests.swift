// Apple platforms only: the exported Core ML streaming models through CoreMLPoseModel (real Core ML: metadata
// and I/O checked on load, compiled once into the caches directory, state kept and reset), on the same
// stream as the pure-Swift model. Linux counterparts: CoreMLStandInTests (the adapter's logic with a fake
// model) and GoldenFixtureTests.testReferenceModelStreamsLikeRuntimeRef.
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
        XCTAssertEqual(model.isStateful, name == "SmartPoserStreaming.mlpackage")
        var worst = 0.0
        var firstRun: [[Double]] = []
        for pass in 0..<2 {  // the second pass after reset() must start from an empty window again
            for (n, (frame, want)) in zip(s.frames, s.outputs).enumerated() {
                let out = try model.push(frame: frame)  // every frame, in order: the model keeps its window
                XCTAssertEqual(out == nil, want == nil, "push \(n): warm-up differs")
                guard let joints = out?.joints else { continue }
                if pass == 0 { firstRun.append(joints) } else if n < 20 { XCTAssertEqual(joints, firstRun[n - Layout.outputLag], "push \(n) after reset") }
                guard let w = want, pass == 0 else { continue }
                worst = max(worst, zip(joints, w.jointsSpan).map { abs($0 - $1) }.max()!)
            }
            if pass == 1 { break }
            model.reset()
        }
        // the mixed-precision tolerance of export/config.py for this package, as the fixture carries it
        let tolerance = try XCTUnwrap(s.toleranceCoreMLJoints[name], "stream.json has no Core ML tolerance for \(name)")
        XCTAssertLessThanOrEqual(worst, tolerance, "\(name) vs runtime_ref: \(worst)")
    }

    func testStatelessStreamingModel() throws { try run("SmartPoserStreamingStateless.mlpackage") }

    func testStatefulStreamingModel() throws {
        guard Availability.statefulCoreML != nil else { throw XCTSkip("stateful Core ML needs iOS 18 / macOS 15") }
        try run("SmartPoserStreaming.mlpackage")
    }
}
#endif
