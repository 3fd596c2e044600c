import Foundation
import XCTest

@testable import SmartPoserKit

/// The model bundled in the package (Resources/DefaultModel), without any Python fixture.
final class DefaultModelTests: XCTestCase {
    func testBundledDefaultModelGivesAPlausibleArm() throws {
        let model = try SmartPoserKit.defaultModel()
        #if !canImport(CoreML)
        XCTAssertTrue((model as? RollingWindowModel)?.base is ReferencePoseModel, "off Apple platforms the default is the pure-Swift model")
        #endif
        XCTAssertEqual(model.window, Layout.window)
        XCTAssertEqual(model.outputLag, Layout.outputLag)
        // a wearer standing still: phone and watch level, no acceleration, the wrist 0.6 m from the pocket
        let enc = try FeatureEncoder(armSpan: 1.7)
        let frame = try enc.encode(phoneRot: .identity, watchRot: .identity, phoneAcc: .zero, watchAcc: .zero, distance: 0.6, index: nil)
        var last: ModelOutput = ([], 0)
        for _ in 0..<Layout.window {
            if let out = try model.push(frame: frame) { last = out }  // every frame: the model keeps its window
        }
        let j = last.joints
        XCTAssertEqual(j.count, 9)
        XCTAssertTrue(j.allSatisfy { $0.isFinite } && last.distance.isFinite, "\(j)")
        let shoulder = Vec3(j[0], j[1], j[2]), elbow = Vec3(j[3], j[4], j[5]), wrist = Vec3(j[6], j[7], j[8])
        XCTAssertLessThan(shoulder.norm, 0.05, "shoulder at the origin (arm spans): \(shoulder)")
        for (name, bone) in [("upper arm", (elbow - shoulder).norm), ("forearm", (wrist - elbow).norm)] {
            XCTAssertTrue((0.08...0.3).contains(bone), "\(name) \(bone) arm spans")
        }
        XCTAssertTrue((0.15...0.55).contains((wrist - shoulder).norm), "shoulder-wrist \((wrist - shoulder).norm) arm spans")
        XCTAssertEqual(last.distance, 0.6 / 1.7, accuracy: 0.25, "corrected distance near the raw one")
    }

    func testBundledWeightsAreTheShippedCheckpoints() throws {
        let bundle = try WeightsBundle.load(DefaultModelResources.weights)
        XCTAssertEqual(bundle.config.window, Layout.window)
        XCTAssertEqual(bundle.sourceSha256.count, 64, "names the checkpoint it came from")
        let fixture = GoldenFixtureTests.dir.appendingPathComponent("weights.json")
        if FileManager.default.fileExists(atPath: fixture.path) {  // when fixtures exist, they are the same checkpoint
            XCTAssertEqual(try WeightsBundle.load(fixture).sourceSha256, bundle.sourceSha256,
                           "rerun `python tools/ios_resources.py` after changing the shipped checkpoint")
        }
    }
}
