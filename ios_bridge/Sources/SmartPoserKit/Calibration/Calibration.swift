import Foundation

/// Side-by-side frame alignment and T-pose offsets: the formulas of runtime_ref/calibration.py, one to one.
///
/// Global frame = the wearer's body frame at T-pose (x forward, y left, z up).
/// Side by side: A = mean(R_phone) mean(R_watch)^T; biases = mean user acceleration (m/s^2, device frame).
/// Each mean is over the phase's inliers: one bad sample does not decide a calibration (`calibrate`).
/// T-pose: y_body = horizontal part of the watch's x axis (along the forearm), x_body = y_body x z,
/// G = [x_body y_body z]^T; O_p = (G R_p)^T; O_w = (G A R_w)^T TPOSE_FOREARM.
/// Run time: R_phone = G R_p O_p, R_watch = G A R_w O_w, a = G R (a - bias).
public struct Calibration: Codable, Equatable, Sendable {
    public var watchAlignment: Mat3
    public var globalFromPhoneRef: Mat3
    public var phoneOffset: Mat3
    public var watchOffset: Mat3
    public var phoneAccBias: Vec3
    public var watchAccBias: Vec3

    /// The forearm frame at T-pose in body coordinates (x along the arm to the left, z up, palm down).
    public static let tposeForearm = Mat3([0, -1, 0, 1, 0, 0, 0, 0, 1])
    public static let minSamples = 10
    public static let maxStillSpreadDegrees = 5.0
    public static let minHorizontalForearm = 0.5
    /// A T-pose sample further than this (degrees) from the phase's medoid is left out.
    public static let maxTposeOutlierDegrees = 15.0
    /// A still sample whose user acceleration is this far (g) from the median is left out.
    public static let maxStillAccDeviationG = 0.2
    /// A phase with fewer inliers than this fraction of its samples failed (the device moved).
    public static let minInlierFraction = 0.8

    public init(watchAlignment: Mat3, globalFromPhoneRef: Mat3, phoneOffset: Mat3, watchOffset: Mat3,
                phoneAccBias: Vec3, watchAccBias: Vec3) {
        self.watchAlignment = watchAlignment
        self.globalFromPhoneRef = globalFromPhoneRef
        self.phoneOffset = phoneOffset
        self.watchOffset = watchOffset
        self.phoneAccBias = phoneAccBias
        self.watchAccBias = watchAccBias
    }

    /// The phase's checked, normalised quaternions; too few samples fail the phase.
    private static func quaternions(_ samples: [DeviceSample], _ phase: CalibrationPhase,
                                    device: String) throws -> [Quaternion] {
        guard samples.count >= minSamples else {
            throw SmartPoserError.calibration(phase: phase, reason: "\(device): \(samples.count) samples in the "
                                              + "\(phase.displayName) phase, need >= \(minSamples)")
        }
        let field = phase == .still ? "\(device)_quat" : "tpose_\(device)_quat"
        return try samples.enumerated().map { try $1.attitude.validated(field: field, index: $0) }
    }

    /// Fails the phase when fewer than `minSamples` or `minInlierFraction` of its samples are kept.
    private static func requireEnough(_ keep: [Bool], _ phase: CalibrationPhase, device: String, what: String) throws {
        let n = keep.count, k = keep.filter { $0 }.count
        if k < minSamples || Double(k) < minInlierFraction * Double(n) {
            throw SmartPoserError.calibration(phase: phase, reason: "\(device): moved during the \(phase.displayName) "
                                              + "phase (\(n - k) of \(n) samples \(what)); keep still and repeat that phase")
        }
    }

    private static func still(_ samples: [DeviceSample], device: String, outliers: inout Int) throws -> (Mat3, Vec3) {
        let q = try quaternions(samples, .still, device: device)
        let acc = try samples.enumerated().map {
            try checkedVector($1.userAcceleration, field: "\(device)_acc", index: $0)
        }
        var keep = medoidInliers(q, limitDegrees: maxStillSpreadDegrees)
        try requireEnough(keep, .still, device: device, what: "more than \(maxStillSpreadDegrees) deg from the others")
        let kept = acc.indices.filter { keep[$0] }
        let med = Vec3(median(kept.map { acc[$0].x }), median(kept.map { acc[$0].y }), median(kept.map { acc[$0].z }))
        for i in acc.indices where (acc[i] - med).norm / Layout.gravity > maxStillAccDeviationG { keep[i] = false }
        try requireEnough(keep, .still, device: device, what: "accelerated more than \(maxStillAccDeviationG) g")
        let inliers = q.indices.filter { keep[$0] }
        let rotations = inliers.map { q[$0].matrix }
        let mean = meanRotation(rotations)
        var spread = 0.0
        for r in rotations {
            let p = mean.transpose * r
            let c = max(-1, min(1, (p[0, 0] + p[1, 1] + p[2, 2] - 1) / 2))
            spread = max(spread, acos(c) * 180 / .pi)
        }
        guard spread <= maxStillSpreadDegrees else {
            throw SmartPoserError.calibration(phase: .still, reason: "\(device): moved during the side-by-side phase ("
                                              + "\(spread) deg > \(maxStillSpreadDegrees) deg); keep both devices still and repeat")
        }
        outliers = samples.count - inliers.count
        let sum = inliers.reduce(Vec3.zero) { $0 + acc[$1] }
        return (mean, sum * (1.0 / Double(inliers.count)))
    }

    private static func tpose(_ samples: [DeviceSample], device: String, outliers: inout Int) throws -> Mat3 {
        let q = try quaternions(samples, .tpose, device: device)
        let keep = medoidInliers(q, limitDegrees: maxTposeOutlierDegrees)
        try requireEnough(keep, .tpose, device: device, what: "more than \(maxTposeOutlierDegrees) deg from the others")
        outliers = keep.filter { !$0 }.count
        return meanRotation(q.indices.filter { keep[$0] }.map { q[$0].matrix })
    }

    /// Both phases' raw samples -> calibration. Outliers are left out (runtime_ref/calibration.py,
    /// "Outliers"): a sample further than `maxStillSpreadDegrees` (still) or `maxTposeOutlierDegrees` (T-pose)
    /// from its phase's medoid, or a still sample accelerated more than `maxStillAccDeviationG` from the
    /// median. A phase that cannot calibrate (too few samples or inliers, the forearm not horizontal) throws
    /// `SmartPoserError.calibration` naming it.
    public static func calibrate(stillPhone: [PhoneSample], stillWatch: [WatchSample],
                                 tposePhone: [PhoneSample], tposeWatch: [WatchSample]) throws -> Calibration {
        var outliers = CalibrationOutliers()
        return try calibrate(stillPhone: stillPhone, stillWatch: stillWatch, tposePhone: tposePhone,
                             tposeWatch: tposeWatch, outliers: &outliers)
    }

    /// `calibrate`, and how many samples of each phase and device it left out (set only when it succeeds).
    public static func calibrate(stillPhone: [PhoneSample], stillWatch: [WatchSample], tposePhone: [PhoneSample],
                                 tposeWatch: [WatchSample], outliers: inout CalibrationOutliers) throws -> Calibration {
        var out = CalibrationOutliers()
        let (rpStill, biasP) = try still(stillPhone, device: "phone", outliers: &out.stillPhone)
        let (rwStill, biasW) = try still(stillWatch, device: "watch", outliers: &out.stillWatch)
        let a = rpStill * rwStill.transpose
        let rpT = try tpose(tposePhone, device: "phone", outliers: &out.tposePhone)
        let rwT = a * (try tpose(tposeWatch, device: "watch", outliers: &out.tposeWatch))
        let forearm = rwT.column0
        let horiz = Vec3(forearm.x, forearm.y, 0)
        guard horiz.norm >= minHorizontalForearm else {
            throw SmartPoserError.calibration(phase: .tpose, reason: "tpose_watch_quat: the forearm is not horizontal "
                                              + "during the T-pose (horizontal part \(horiz.norm) < \(minHorizontalForearm)); "
                                              + "hold the arm out sideways")
        }
        let yBody = horiz * (1 / horiz.norm)
        let z = Vec3(0, 0, 1)
        let xBody = yBody.cross(z)
        let g = Mat3(columns: xBody, yBody, z).transpose
        outliers = out
        return Calibration(watchAlignment: a, globalFromPhoneRef: g, phoneOffset: (g * rpT).transpose,
                           watchOffset: (g * rwT).transpose * tposeForearm, phoneAccBias: biasP, watchAccBias: biasW)
    }

    /// Calibrated phone (thigh) and watch (forearm) orientation in the global frame, and accelerations in m/s^2.
    public func apply(phone: DeviceSample, watch: DeviceSample, index: Int? = nil)
        throws -> (phoneRot: Mat3, watchRot: Mat3, phoneAcc: Vec3, watchAcc: Vec3) {
        let rp = try phone.attitude.validated(field: "phone_quat", index: index).matrix
        let rw = watchAlignment * (try watch.attitude.validated(field: "watch_quat", index: index).matrix)
        let ap = try checkedVector(phone.userAcceleration, field: "phone_acc", index: index)
        let aw = try checkedVector(watch.userAcceleration, field: "watch_acc", index: index)
        let g = globalFromPhoneRef
        return (g * rp * phoneOffset, g * rw * watchOffset, g * (rp * (ap - phoneAccBias)), g * (rw * (aw - watchAccBias)))
    }
}
