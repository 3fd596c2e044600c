import Foundation

// Shared value checks of the sample types (internal).

func checkedTime(_ t: Double, stream: String, index: Int) throws -> Double {
    guard t.isFinite else { throw SmartPoserError.invalidSample(field: "\(stream).timestamp", index: index, reason: "not finite") }
    return t
}

func checkedVector(_ v: Vec3, field: String, index: Int?) throws -> Vec3 {
    guard v.isFinite else { throw SmartPoserError.invalidSample(field: field, index: index, reason: "contains NaN or inf") }
    return v
}
