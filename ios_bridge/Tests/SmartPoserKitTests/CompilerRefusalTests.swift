// Linux: the Swift 6 compiler itself refuses the unsafe ways to share a session. Each snippet is compiled
// (through SIL, where the data-race checks run) against the SmartPoserKit module this test run built.
#if os(Linux)
import Foundation
import XCTest

final class CompilerRefusalTests: XCTestCase {
    /// The `Modules` folder beside the test binary (`.build/<triple>/debug/Modules`).
    static var modules: URL {
        URL(fileURLWithPath: CommandLine.arguments[0]).resolvingSymlinksInPath().deletingLastPathComponent().appendingPathComponent("Modules")
    }

    /// Compile `source` in the Swift 6 language mode; returns the exit status and the diagnostics.
    func compile(_ source: String) throws -> (status: Int32, diagnostics: String) {
        let modules = Self.modules
        guard FileManager.default.fileExists(atPath: modules.appendingPathComponent("SmartPoserKit.swiftmodule").path) else {
            XCTFail("no SmartPoserKit.swiftmodule in \(modules.path)")
            throw CocoaError(.fileNoSuchFile)
        }
        let dir = FileManager.default.temporaryDirectory.appendingPathComponent("smartposer-refusal-\(UUID().uuidString)")
        try FileManager.default.createDirectory(at: dir, withIntermediateDirectories: true)
        defer { try? FileManager.default.removeItem(at: dir) }
        let file = dir.appendingPathComponent("snippet.swift")
        try Data(source.utf8).write(to: file)
        let swiftc = Process()
        swiftc.executableURL = URL(fileURLWithPath: "/usr/bin/env")
        // swiftc's own module cache (shared with every build of this user): a few tenths of a second per snippet
        swiftc.arguments = ["swiftc", "-emit-sil", "-o", "/dev/null", "-swift-version", "6", "-parse-as-library",
                            "-I", modules.path, file.path]
        let err = Pipe()
        swiftc.standardError = err
        swiftc.standardOutput = FileHandle.nullDevice
        try swiftc.run()
        let text = String(decoding: err.fileHandleForReading.readDataToEndOfFile(), as: UTF8.self)
        swiftc.waitUntilExit()
        return (swiftc.terminationStatus, text)
    }

    func testTheSafeFormCompiles() throws {
        // the control: the harness compiles what is allowed, so the refusals below are the checker's
        let r = try compile("""
            import SmartPoserKit
            func track(_ model: ReferencePoseModel) async throws -> Int {
                let session = try SmartPoserSession(model: model, armSpan: 1.7)
                let tracker = SmartPoserTracker(session: session, sources: [.recording([])])
                var n = 0
                for await _ in tracker.poses { n += 1 }
                return n
            }
            """)
        XCTAssertEqual(r.status, 0, r.diagnostics)
    }

    /// The README's Swift snippet compiles as written (Swift 6 language mode), with its free names declared.
    func testTheReadmesSwiftSnippetCompiles() throws {
        let readme = URL(fileURLWithPath: #filePath).deletingLastPathComponent().deletingLastPathComponent()
            .deletingLastPathComponent().deletingLastPathComponent().appendingPathComponent("README.md")
        let text = try String(contentsOf: readme, encoding: .utf8)
        let swift = try XCTUnwrap(text.components(separatedBy: "```swift\n").dropFirst().first?.components(separatedBy: "```").first,
                                  "README.md has no ```swift block")
        XCTAssertTrue(swift.contains("for await pose in tracker.poses"), "the README shows the async API")
        let r = try compile("""
            import SmartPoserKit
            func show(_ pose: Pose) {}
            func readme(stored: Calibration, link: WatchLinkReceiver, uwb: UWBSource, mine: SmartPoserSession,
                        p: PhoneSample, w: WatchSample) async throws {
            \(swift)
            _ = poses
            }
            """)
        XCTAssertEqual(r.status, 0, r.diagnostics)
    }

    func testTwoTasksCannotShareASession() throws {
        let r = try compile("""
            import SmartPoserKit
            func race(_ session: SmartPoserSession, _ p: PhoneSample, _ w: WatchSample) {
                Task.detached { _ = session.push(phone: p) }
                Task.detached { _ = session.push(watch: w) }
            }
            """)
        XCTAssertNotEqual(r.status, 0, "two tasks pushing into one session must not compile")
        XCTAssertTrue(r.diagnostics.contains("snippet.swift:3:10: error: passing closure as a 'sending' parameter risks causing data races"), r.diagnostics)
    }

    func testASendableClosureCannotCaptureASession() throws {
        let r = try compile("""
            import SmartPoserKit
            import Dispatch
            func race(_ session: SmartPoserSession, _ p: PhoneSample) {
                DispatchQueue.global().async { _ = session.push(phone: p) }
            }
            """)
        XCTAssertNotEqual(r.status, 0)
        XCTAssertTrue(r.diagnostics.contains("non-Sendable type 'SmartPoserSession'"), r.diagnostics)
    }

    func testASessionHandedToATrackerCannotBeUsedByItsMaker() throws {
        let r = try compile("""
            import SmartPoserKit
            func handOver(_ model: ReferencePoseModel, _ p: PhoneSample) throws {
                let session = try SmartPoserSession(model: model, armSpan: 1.7)
                let tracker = SmartPoserTracker(session: session, sources: [])
                _ = session.push(phone: p)
                _ = tracker
            }
            """)
        XCTAssertNotEqual(r.status, 0, "the session belongs to the tracker once sent")
        XCTAssertTrue(r.diagnostics.contains("sending 'session' risks causing data races"), r.diagnostics)
    }
}
#endif
