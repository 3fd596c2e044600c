// Linux (no Core ML): CoreMLPoseModel and CompiledModelCache against the Core ML stand-in and a fake model.
// On Apple platforms the real framework is used instead and CoreMLModelTests runs the real exported models.
#if !canImport(CoreML)
import Foundation
import XCTest

@testable import SmartPoserKit
#if os(Linux)
@testable import AppleStandIns
#endif

final class CoreMLStandInTests: XCTestCase {
    /// Frame n of a test stream: feature k = n + k / 128 (exact in float32).
    func frame(_ n: Int) -> [Double] { (0..<Layout.nFeatures).map { Double(n) + Double($0) / 128 } }

    func expectMismatch(_ fake: FakeStreamingModel, _ what: String, file: StaticString = #filePath, line: UInt = #line) {
        XCTAssertThrowsError(try CoreMLPoseModel(model: fake.model()), what, file: file, line: line) { e in
            guard case SmartPoserError.modelMismatch = e else { return XCTFail("\(what): \(e)", file: file, line: line) }
        }
    }

    func testMetadataCheckRefusesAnotherWindowRateLagOrLayout() throws {
        XCTAssertNoThrow(try CoreMLPoseModel(model: FakeStreamingModel(stateful: false).model()))
        let bad = [(Layout.metadataKeyWindow, "100"), (Layout.metadataKeyRate, "30"), (Layout.metadataKeyOutputLag, "4"),
                   (Layout.metadataKeyLayoutVersion, "2"), (Layout.metadataKeyOutputIndex, "118")]
        for (key, value) in bad {
            let fake = FakeStreamingModel(stateful: false)
            fake.creatorDefined[key] = value
            expectMismatch(fake, "\(key) = \(value)")
        }
        let missing = FakeStreamingModel(stateful: true)
        missing.creatorDefined[Layout.metadataKeyWindow] = nil
        expectMismatch(missing, "no window key")
        let renamed = FakeStreamingModel(stateful: false)
        renamed.inputs = ["frame": ExportIO.frameShape, "state_in": ExportIO.windowShape]
        expectMismatch(renamed, "window_in renamed")
        let reshaped = FakeStreamingModel(stateful: true)
        reshaped.outputs[ExportIO.joints] = [1, 125, 9]
        expectMismatch(reshaped, "joints of every frame")
    }

    /// Push `frames` into the model; returns the joints of every push (nil for the first five).
    func stream(_ model: CoreMLPoseModel, _ frames: Range<Int>) throws -> [[Double]?] {
        try frames.map { try model.push(frame: frame($0))?.joints }
    }

    func testStatefulPathKeepsAndResetsItsState() throws {
        let fake = FakeStreamingModel(stateful: true)
        let model = try CoreMLPoseModel(model: fake.model())
        XCTAssertTrue(model.isStateful)
        let out = try stream(model, 0..<140)
        for (n, joints) in out.enumerated() {
            if n < Layout.outputLag { XCTAssertNil(joints, "push \(n): frame n-5 does not exist yet"); continue }
            XCTAssertEqual(joints, Array(frame(n - Layout.outputLag)[0..<9]), "push \(n): the state must hold frame n-5 at index 119")
        }
        XCTAssertEqual(fake.calls.count, 140, "the model runs on every push, the first five included")
        XCTAssertTrue(fake.calls.allSatisfy { Set($0.keys) == [ExportIO.frame] }, "a stateful model gets only the frame")
        model.reset()
        let again = try stream(model, 500..<506)
        XCTAssertEqual(again.prefix(5).compactMap { $0 }.count, 0, "after reset the warm-up starts again")
        XCTAssertEqual(again[5], Array(frame(500)[0..<9]), "after reset the first frame fills a fresh state")
    }

    func testStatelessPathPassesTheWindowInAndOut() throws {
        let fake = FakeStreamingModel(stateful: false)
        let model = try CoreMLPoseModel(model: fake.model())
        XCTAssertFalse(model.isStateful)
        let out = try stream(model, 0..<130)
        for (n, joints) in out.enumerated() { XCTAssertEqual(joints, n < 5 ? nil : Array(frame(n - 5)[0..<9]), "push \(n)") }
        let first = try XCTUnwrap(fake.calls.first?[ExportIO.windowIn])
        XCTAssertTrue((0..<first.count).allSatisfy { first[$0].doubleValue == 0 }, "the first call starts from zeros")
        for k in 1..<fake.calls.count {
            XCTAssertTrue(fake.calls[k][ExportIO.windowIn] === fake.returnedWindows[k - 1], "call \(k): window_in must be the previous window_out")
        }
        model.reset()
        _ = try stream(model, 0..<1)
        let afterReset = try XCTUnwrap(fake.calls.last?[ExportIO.windowIn])
        XCTAssertTrue((0..<afterReset.count).allSatisfy { afterReset[$0].doubleValue == 0 }, "reset starts again from zeros")
    }

    func testInputsAndOutputsAreTheExportsNamesShapesAndStrides() throws {
        let url = GoldenFixtureTests.dir.appendingPathComponent("io_spec.json")
        guard FileManager.default.fileExists(atPath: url.path) else {
            return XCTFail("missing fixture \(url.path): run `smartposer fixtures \(GoldenFixtureTests.dir.path)` first")
        }
        let spec = try JSONSerialization.jsonObject(with: Data(contentsOf: url)) as! [String: Any]
        let artifacts = spec["artifacts"] as! [String: [String: Any]]
        for (key, stateful) in [("coreml_streaming", true), ("coreml_streaming_stateless", false)] {
            let a = try XCTUnwrap(artifacts[key], key)
            func tensors(_ k: String) -> [String: (shape: [Int], strides: [Int], dtype: String)] {
                Dictionary(uniqueKeysWithValues: (a[k] as! [[String: Any]]).map {
                    ($0["name"] as! String, ($0["shape"] as! [Int], $0["strides"] as! [Int], $0["dtype"] as! String))
                })
            }
            let inputs = tensors("inputs"), outputs = tensors("outputs"), states = tensors("states")
            XCTAssertEqual(ExportIO.inputs(stateful: stateful), inputs.mapValues { $0.shape }, "\(key) inputs")
            XCTAssertEqual(ExportIO.outputs(stateful: stateful), outputs.mapValues { $0.shape }, "\(key) outputs")
            XCTAssertEqual(ExportIO.states(stateful: stateful), states.mapValues { $0.shape }, "\(key) states")
            // what the adapter actually sends
            let fake = FakeStreamingModel(stateful: stateful)
            let model = try CoreMLPoseModel(model: fake.model())
            _ = try stream(model, 0..<3)
            for call in fake.calls {
                XCTAssertEqual(Set(call.keys), Set(inputs.keys), "\(key): input names")
                for (name, t) in inputs {
                    let sent = try XCTUnwrap(call[name])
                    XCTAssertEqual(sent.shape.map { $0.intValue }, t.shape, "\(key).\(name) shape")
                    XCTAssertEqual(sent.strides.map { $0.intValue }, t.strides, "\(key).\(name) strides")
                    XCTAssertEqual(t.dtype, "float32")
                    XCTAssertEqual(sent.dataType, .float32, "\(key).\(name) dtype")
                }
            }
        }
    }

    /// A fake `.mlpackage`: a manifest and a spec carrying the toolkit version as Core ML's protobuf does.
    func makePackage(in dir: URL, version: String, weights: [UInt8]) throws -> URL {
        let pkg = dir.appendingPathComponent("SmartPoserStreamingStateless.mlpackage")
        let data = pkg.appendingPathComponent("Data/com.apple.CoreML", isDirectory: true)
        try FileManager.default.createDirectory(at: data, withIntermediateDirectories: true)
        try Data("{\"fileFormatVersion\": \"1.0.0\"}".utf8).write(to: pkg.appendingPathComponent("Manifest.json"))
        var spec = Data([0x0a, 0x20]) + Data(Layout.metadataKeyToolkitVersion.utf8)
        spec += Data([0x12, UInt8(version.utf8.count)]) + Data(version.utf8)
        try spec.write(to: data.appendingPathComponent("model.mlmodel"))
        try Data(weights).write(to: data.appendingPathComponent("weight.bin"))
        return pkg
    }

    /// Loading (compile and load) runs off the caller's actor: an app's main actor awaits it.
    @MainActor
    func testLoadRunsOffTheCallersActor() async throws {
        XCTAssertTrue(Thread.isMainThread, "the test runs on the main actor")
        let tmp = FileManager.default.temporaryDirectory.appendingPathComponent("smartposer-load-\(UUID().uuidString)")
        defer { try? FileManager.default.removeItem(at: tmp) }
        let pkg = try makePackage(in: tmp, version: "0.9.0", weights: [4, 5, 6])
        let onMain = Locked<[Bool]>([])
        let cache = CompiledModelCache(directory: tmp.appendingPathComponent("cache")) { url in
            onMain.withLock { $0.append(Thread.isMainThread) }
            let out = tmp.appendingPathComponent("compiled.mlmodelc")
            try FileManager.default.createDirectory(at: out, withIntermediateDirectories: true)
            return out
        }
        MLModel.standInLoader = { _, _ in
            onMain.withLock { $0.append(Thread.isMainThread) }
            return FakeStreamingModel(stateful: true).behavior
        }
        defer { MLModel.standInLoader = nil }
        let model = try await CoreMLPoseModel.load(url: pkg, cache: cache)
        XCTAssertEqual(onMain.current, [false, false], "compiled and loaded, both off the main thread")
        XCTAssertTrue(model.isStateful)
        XCTAssertNil(try model.push(frame: frame(0)), "a working model, the caller's to use")
    }

    func testCacheKeyOfTheRealExportCarriesItsToolkitVersion() throws {
        // the package's bundled export (Resources/DefaultModel, written by the converter like any export):
        // the fixtures write their own Core ML packages on Apple platforms only
        let pkg = DefaultModelResources.folder.appendingPathComponent("SmartPoserStreamingStateless.mlpackage")
        guard FileManager.default.fileExists(atPath: pkg.path) else { return XCTFail("missing fixture \(pkg.path)") }
        let cache = CompiledModelCache(directory: FileManager.default.temporaryDirectory.appendingPathComponent("unused"))
        let key = try cache.key(for: pkg)
        XCTAssertTrue(key.hasPrefix("SmartPoserStreamingStateless-v"), key)
        XCTAssertFalse(key.contains("-vunknown-"), "com.smartposer.toolkit_version not found in the spec: \(key)")
        XCTAssertEqual(try cache.key(for: pkg), key, "stable")
    }

    func testCallersConfigurationIsCopiedAndEachModelVersionCompilesOnce() throws {
        let tmp = FileManager.default.temporaryDirectory.appendingPathComponent("smartposer-cache-\(UUID().uuidString)")
        defer { try? FileManager.default.removeItem(at: tmp) }
        let pkg = try makePackage(in: tmp, version: "0.9.0", weights: [1, 2, 3])
        let compiled = Locked(0)  // the compiler is @Sendable: models may load on any task
        let cache = CompiledModelCache(directory: tmp.appendingPathComponent("cache")) { url in
            let n = compiled.withLock { $0 += 1; return $0 }
            let out = tmp.appendingPathComponent("compiled-\(n).mlmodelc")
            try FileManager.default.createDirectory(at: out, withIntermediateDirectories: true)
            try Data(url.lastPathComponent.utf8).write(to: out.appendingPathComponent("model.espresso"))
            return out
        }
        let urls = Locked<[URL]>([])  // the loader may run on any thread: it is @Sendable
        MLModel.standInLoader = { url, _ in
            urls.withLock { $0.append(url) }
            return FakeStreamingModel(stateful: false).behavior
        }
        defer { MLModel.standInLoader = nil }

        let mine = MLModelConfiguration()
        mine.computeUnits = .all
        let m1 = try CoreMLPoseModel(url: pkg, configuration: mine, cache: cache)
        XCTAssertEqual(compiled.current, 1)
        XCTAssertEqual(mine.computeUnits, .all, "the caller's configuration is not modified")
        XCTAssertFalse(m1.model.configuration === mine, "the model holds a copy")
        XCTAssertEqual(m1.model.configuration.computeUnits, .all, "the caller's choice is respected")
        mine.computeUnits = .cpuAndGPU
        XCTAssertEqual(m1.model.configuration.computeUnits, .all, "later changes to the caller's object do not reach the model")

        let m2 = try CoreMLPoseModel(url: pkg, cache: cache)
        XCTAssertEqual(compiled.current, 1, "the same package version is compiled once")
        XCTAssertEqual(cache.compileCount, 1)
        XCTAssertEqual(m2.model.configuration.computeUnits, .cpuOnly, "the default configuration is CPU-only")
        let loaded = urls.current
        XCTAssertEqual(loaded, [loaded[0], loaded[0]], "both load the cached .mlmodelc")
        XCTAssertTrue(loaded[0].path.hasPrefix(cache.directory.path))
        let key = try cache.key(for: pkg)
        XCTAssertTrue(key.contains("-v0.9.0-"), key)

        // a new export (new weights) is a new version: compiled again, the old entry replaced
        try Data([9, 9, 9, 9]).write(to: pkg.appendingPathComponent("Data/com.apple.CoreML/weight.bin"))
        _ = try CoreMLPoseModel(url: pkg, cache: cache)
        XCTAssertEqual(compiled.current, 2)
        XCTAssertEqual(try FileManager.default.contentsOfDirectory(atPath: cache.directory.path).count, 1)
        _ = try CoreMLPoseModel(url: pkg, cache: cache)
        XCTAssertEqual(compiled.current, 2)

        // without a loader (a real Linux box) loading is a package error, not a crash
        MLModel.standInLoader = nil
        XCTAssertThrowsError(try CoreMLPoseModel(url: pkg, cache: cache)) { e in
            guard case SmartPoserError.platformUnavailable = e else { return XCTFail("\(e)") }  // the stand-in's error, mapped
        }
    }
}
#endif
