import Foundation

/// Side-by-side frame alignment and T-pose offsets: the formulas of runtime_ref/calibration.py, one to one.
///
/// Global frame = the wearer's body frame at T-pose (x forward, y left, z up).
/// Side by side: A = mean(R_phone) mean(R_watch)^T; biases = mean user acceleration (m/s^2, device frame).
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

    public init(watchAlignment: Mat3, globalFromPhoneRef: Mat3, phoneOffset: Mat3, watchOffset: Mat3,
                phoneAccBias: Vec3, watchAccBias: Vec3) {
        self.watchAlignment = watchAlignment
        self.globalFromPhoneRef = globalFromPhoneRef
        self.phoneOffset = phoneOffset
        self.watchOffset = watchOffset
        self.phoneAccBias = phoneAccBias
        self.watchAccBias = watchAccBias
    }

    private static func still(_ samples: [DeviceSample], device: String) throws -> (Mat3, Vec3) {
        guard samples.count >= minSamples else {
            throw SmartPoserError.calibration("\(device): \(samples.count) samples in the side-by-side phase, need >= \(minSamples)")
        }
        var rotations: [Mat3] = []
        var acc = Vec3.zero
        for (i, s) in samples.enumerated() {
            rotations.append(try s.attitude.validated(field: "\(device)_quat", index: i).matrix)
            acc = acc + (try checkedVector(s.userAcceleration, field: "\(device)_acc", index: i))
        }
        let mean = meanRotation(rotations)
        var spread = 0.0
        for r in rotations {
            let p = mean.transpose * r
            let c = max(-1, min(1, (p[0, 0] + p[1, 1] + p[2, 2] - 1) / 2))
            spread = max(spread, acos(c) * 180 / .pi)
        }
        guard spread <= maxStillSpreadDegrees else {
            throw SmartPoserError.calibration("\(device): moved during the side-by-side phase (\(spread) deg); keep both devices still and repeat")
        }
        return (mean, acc * (1.0 / Double(samples.count)))
    }

    /// Both phases' raw samples -> calibration.
    public static func calibrate(stillPhone: [PhoneSample], stillWatch: [WatchSample],
                                 tposePhone: [PhoneSample], tposeWatch: [WatchSample]) throws -> Calibration {
        let (rpStill, biasP) = try still(stillPhone, device: "phone")
        let (rwStill, biasW) = try still(stillWatch, device: "watch")
        let a = rpStill * rwStill.transpose
        for (name, s) in [("phone", tposePhone), ("watch", tposeWatch)] where s.count < minSamples {
            throw SmartPoserError.calibration("\(name): \(s.count) samples in the T-pose phase, need >= \(minSamples)")
        }
        let rpT = meanRotation(try tposePhone.enumerated().map { try $1.attitude.validated(field: "tpose_phone_quat", index: $0).matrix })
        let rwT = a * meanRotation(try tposeWatch.enumerated().map { try $1.attitude.validated(field: "tpose_watch_quat", index: $0).matrix })
        let forearm = rwT.column0
        let horiz = Vec3(forearm.x, forearm.y, 0)
        guard horiz.norm >= minHorizontalForearm else {
            throw SmartPoserError.calibration("the forearm is not horizontal during the T-pose; hold the arm out sideways")
        }
        let yBody = horiz * (1 / horiz.norm)
        let z = Vec3(0, 0, 1)
        let xBody = yBody.cross(z)
        let g = Mat3(columns: xBody, yBody, z).transpose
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
