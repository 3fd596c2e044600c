import Foundation

/// The one object an app uses: calibrate once, then feed phone, watch and UWB samples and get poses.
///
/// Pipeline: `FrameAssembler` (three streams -> 25 Hz frames) -> `Calibration.apply` -> `FeatureEncoder`
/// -> `RollingWindow` -> `PoseModel` -> `PoseDecoder` (metres, 200 ms behind).
///
/// Bad samples (NaN, non-unit quaternions, timestamps going backwards) are thrown as `SmartPoserError` and
/// leave the session as it was; a frame whose watch or UWB data is stale (FrameAssembler limits) is not
/// pushed into the window and is counted in `staleFrames`. Not thread-safe: feed it from one serial queue.
public final class SmartPoserSession: SampleSink {
    public let model: PoseModel
    public let encoder: FeatureEncoder
    public let decoder: PoseDecoder
    public private(set) var calibration: Calibration?
    public private(set) var staleFrames = 0
    private var assembler = FrameAssembler()
    private var rolling = RollingWindow()
    private var frameIndex = 0

    /// - Parameters:
    ///   - model: `SmartPoserKit.defaultModel()`, a `CoreMLPoseModel` or a `ReferencePoseModel`.
    ///   - armSpan: the wearer's arm span in metres (1.0 - 2.5).
    ///   - upperArm / forearm: the wearer's measured bone lengths in metres (default: the arm span's proportions).
    ///   - calibration: a stored calibration, or nil to `calibrate` first.
    public init(model: PoseModel, armSpan: Double, upperArm: Double? = nil, forearm: Double? = nil, calibration: Calibration? = nil) throws {
        guard model.window == Layout.window, model.outputIndex == Layout.outputIndex else {
            throw SmartPoserError.modelMismatch("window \(model.window) / output index \(model.outputIndex); expected \(Layout.window) / \(Layout.outputIndex)")
        }
        self.model = model
        encoder = try FeatureEncoder(armSpan: armSpan)
        decoder = try PoseDecoder(armSpan: armSpan, upperArm: upperArm, forearm: forearm)
        self.calibration = calibration
    }

    /// Calibrate from the side-by-side and T-pose phases' raw samples (see `Calibration.calibrate`).
    public func calibrate(stillPhone: [PhoneSample], stillWatch: [WatchSample], tposePhone: [PhoneSample], tposeWatch: [WatchSample]) throws {
        calibration = try Calibration.calibrate(stillPhone: stillPhone, stillWatch: stillWatch, tposePhone: tposePhone, tposeWatch: tposeWatch)
    }

    public func feed(phone: PhoneSample) throws -> [Pose] { try handle(try assembler.push(phone: phone)) }
    public func feed(watch: WatchSample) throws -> [Pose] { try handle(try assembler.push(watch: watch)) }
    public func feed(uwb: UWBSample) throws -> [Pose] { try handle(try assembler.push(uwb: uwb)) }
    /// The poses of every waiting frame (end of the session).
    public func finish() throws -> [Pose] { try handle(assembler.flush()) }

    /// Start a new stream with the same calibration: empty assembler and window, the model's state reset.
    public func reset() {
        assembler = FrameAssembler()
        rolling.reset()
        model.reset()
        frameIndex = 0
        staleFrames = 0
    }

    /// Frames before the first UWB reading are skipped; stale frames are counted and skipped.
    private func handle(_ frames: [AssembledFrame]) throws -> [Pose] {
        guard let cal = calibration else {
            if frames.isEmpty { return [] }
            throw SmartPoserError.notCalibrated
        }
        var poses: [Pose] = []
        for f in frames {
            defer { frameIndex += 1 }
            guard f.distance.isFinite else { continue }
            guard f.usable else { staleFrames += 1; continue }
            let c = try cal.apply(phone: f.phone, watch: f.watch, index: frameIndex)
            let feats = try encoder.encode(phoneRot: c.phoneRot, watchRot: c.watchRot, phoneAcc: c.phoneAcc, watchAcc: c.watchAcc,
                                           distance: f.distance, index: frameIndex)
            if let out = try rolling.push(feats, timestamp: f.t) {
                let (joints, distance) = try model.predict(window: rolling.current)
                poses.append(decoder.decode(joints: joints, distance: distance, frameIndex: out.index, timestamp: out.timestamp, ready: out.ready))
            }
        }
        return poses
    }
}
